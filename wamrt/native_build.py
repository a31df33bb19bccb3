"""``python -m wamrt.native_build``: compile the loop's modules (:data:`wamrt.native.MODULES`) with mypyc,
in place, when a source changed since the last build; a no-op when the build is current.

Without a C compiler, or if mypyc refuses, it says so and exits 0: the sources then run interpreted
(slower, same behaviour). ``--force`` rebuilds; ``--clean`` removes the compiled files.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import time

from wamrt import native

BUILD_DIR = native.ROOT / "build" / "native"


def clean() -> int:
    removed = 0
    for m in (*native.MODULES, native.GROUP + "__mypyc"):
        p = native.extension_path(m)
        if p.exists():
            p.unlink()
            removed += 1
    shutil.rmtree(BUILD_DIR, ignore_errors=True)
    return removed


def build() -> None:
    from mypyc.build import mypycify
    from setuptools import setup

    paths = [str(native.source_path(m).relative_to(native.ROOT)) for m in native.MODULES]
    cwd = os.getcwd()
    os.chdir(native.ROOT)
    try:
        extensions = mypycify(paths, group_name=native.GROUP, opt_level="3", target_dir=str(BUILD_DIR / "c"))
        setup(
            name="wamrt-hotpath",
            ext_modules=extensions,
            script_args=["-q", "build_ext", "--inplace", "--build-temp", str(BUILD_DIR / "obj")],
        )
    finally:
        os.chdir(cwd)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m wamrt.native_build", description=__doc__)
    ap.add_argument("--force", action="store_true", help="rebuild even if the build is current")
    ap.add_argument("--clean", action="store_true", help="remove the compiled modules and exit")
    args = ap.parse_args(argv)
    if args.clean:
        print(f"native: removed {clean()} compiled files")
        return 0
    reason = native.stale_reason()
    if reason is None and not args.force:
        print("native: compiled hot path is current")
        return 0
    if shutil.which(os.environ.get("CC", "cc")) is None:
        print("native: no C compiler; the hot path runs interpreted", file=sys.stderr)
        return 0
    print(f"native: compiling {len(native.MODULES)} modules with mypyc ({reason or 'forced'})...", flush=True)
    t0 = time.monotonic()
    started = time.time()
    clean()
    try:
        build()
    except (Exception, SystemExit) as e:  # setuptools reports compiler failures as SystemExit
        clean()
        print(f"native: build failed ({e}); the hot path runs interpreted", file=sys.stderr)
        return 0
    # The build read the sources when it started: date the modules then, so that a source edited during the
    # build (the staleness check compares modification times) makes them stale, not current.
    for m in native.MODULES:
        ext = native.extension_path(m)
        if ext.exists():
            os.utime(ext, (started, started))
    shared = native.extension_path(native.GROUP + "__mypyc")
    if shared.exists():
        os.utime(shared, (started, started))
    left = native.stale_reason()
    if left is not None:
        print(f"native: build outdated ({left}); the hot path runs interpreted", file=sys.stderr)
        return 0
    print(f"native: built in {time.monotonic() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
