"""Run a command on real SocketCAN (``vcan0``) inside a small QEMU guest.

The host kernel of the CI machine has no SocketCAN, so the vcan tests boot the host's own Debian kernel
(``/boot/vmlinuz-<kver>``) under QEMU TCG (never KVM) with a tiny busybox initramfs that:

1. loads virtio-pci, 9p (virtio transport), can, can-raw and vcan (``.ko`` files resolved from
   ``/lib/modules/<kver>/modules.dep`` and decompressed at build time: busybox ``insmod`` cannot read
   ``.ko.xz``/``.ko.zst``);
2. mounts the host root read-only over 9p (``mount_tag=hostroot``), mounts proc, sysfs, devtmpfs and a
   tmpfs ``/run`` (scratch: ``/run/wamrt-tmp``, TMPDIR) inside it, creates ``vcan0`` and brings it up;
3. runs the job script (written by :func:`run_in_vm` into a host temp dir, read through 9p) in a chroot of
   the host root, which prints a begin marker, runs the command from the project dir and prints an end
   marker with its exit code on the serial console;
4. powers the guest off (``poweroff -f``; QEMU runs with ``-no-reboot``, so it exits).

The guest's clock counts instructions (:data:`ICOUNT`), not the host's wall clock: the guest's timing is
then what the guest itself executes, whatever else the host runs. With the default wall clock the guest's
timers and wake-ups depend on when the host schedules QEMU's threads: a protocol round trip in the guest
took ~10 ms of wall clock (670 k instructions), so one busy process elsewhere on this 2-core host, or
a host that had just run the browser tests, pushed the guest's cycles past their reply window and its
safety puck into a heartbeat fault. Counted, the same round trip is 0.67 ms of guest time with or
without host load (``tests/vcan/test_vcan_vm.py`` records it).

Public API: :func:`vm_available`, :func:`build_initramfs`, :func:`run_in_vm` (-> :class:`VmResult`).
The initramfs is cached under ``<tempdir>/wamrt-vcan-vm/`` by kernel version and a hash of its recipe.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import lzma
import os
import platform
import re
import secrets
import shlex
import shutil
import stat
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path

QEMU_BINARY = "qemu-system-x86_64"
BUSYBOX_CANDIDATES = ("/bin/busybox", "/usr/bin/busybox", "/usr/lib/initramfs-tools/bin/busybox")
MODULES = ("virtio_pci", "9pnet_virtio", "9p", "can", "can_raw", "vcan")
"""Kernel modules the guest needs; their dependencies are resolved from ``modules.dep``."""
MOUNT_TAG = "hostroot"
BEGIN = "WAMRT-VM-BEGIN"
END = "WAMRT-VM-END"
FAIL = "WAMRT-VM-FAIL"
GUEST_PATH = "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
ICOUNT = "shift=0,sleep=on"
"""QEMU ``-icount``: guest time advances 1 ns per guest instruction (``shift=0``) while the guest runs, and
at the wall clock's rate while it idles (``sleep=on``, so sleeps and timeouts in the guest still end).
A host that preempts QEMU while the guest runs only stretches the wall time the run takes; guest time
stands still meanwhile. (``sleep=off`` would also skip idle time, but then a guest waiting for a 9p read
of the host's files jumps to its next timer at once and its own timeouts fire early.)"""
RECIPE_VERSION = "4"
"""Bump when the initramfs layout or init script changes (invalidates caches)."""
GUEST_TMP = "/run/wamrt-tmp"
"""The guest's writable scratch directory (a tmpfs). The host's /tmp stays visible, read-only, because the
project itself may live there (CI clones into a temporary folder)."""

INIT_SCRIPT = r"""#!/bin/busybox sh
# wamrt vcan test guest: load modules, mount the host root over 9p, create vcan0, run the job, power off.
/bin/busybox --install -s /bin
export PATH=/bin
mount -t devtmpfs devtmpfs /dev
exec </dev/console >/dev/console 2>&1
mount -t proc proc /proc
mount -t sysfs sysfs /sys
fail() {
    echo "@FAIL@ $*"
    poweroff -f
    sleep 60
}
while read -r m; do
    insmod "/modules/$m" || fail "insmod $m"
done </modules/order
JOB=$(sed -n 's/.*wamrt\.job=\([^ ]*\).*/\1/p' /proc/cmdline)
[ -n "$JOB" ] || fail "no wamrt.job= on the kernel command line"
mkdir -p /host
# 9p over virtio may appear a moment after the module loads
i=0
until mount -t 9p -o trans=virtio,version=9p2000.L,ro,msize=512000,cache=loose @TAG@ /host 2>/dev/null; do
    i=$((i + 1))
    [ "$i" -lt 50 ] || fail "cannot mount 9p tag @TAG@"
    sleep 0.1
done
cp "/host$JOB" /job.sh || fail "cannot read job script /host$JOB"
mount -t proc proc /host/proc || fail "mount proc"
mount -t sysfs sysfs /host/sys || fail "mount sysfs"
mount -t devtmpfs devtmpfs /host/dev || fail "mount devtmpfs"
mkdir -p /host/dev/shm /host/dev/pts 2>/dev/null
mount -t tmpfs -o mode=1777 tmpfs /host/dev/shm 2>/dev/null
mount -t devpts devpts /host/dev/pts 2>/dev/null
mount -t tmpfs -o mode=1777 tmpfs /host/run || fail "mount tmpfs /run"
mkdir -p /host/run/wamrt-tmp && chmod 1777 /host/run/wamrt-tmp
cp /job.sh /host/run/wamrt-job.sh || fail "copy job"
ip link set lo up
if [ -x /host/usr/sbin/ip ] || [ -x /host/sbin/ip ]; then
    chroot /host ip link add dev vcan0 type vcan || fail "ip link add vcan0"
    chroot /host ip link set up vcan0 || fail "ip link set up vcan0"
else
    ip link add dev vcan0 type vcan || fail "busybox ip link add vcan0"
    ip link set up vcan0 || fail "busybox ip link set up vcan0"
fi
chroot /host /bin/sh /run/wamrt-job.sh
echo "guest: job shell exited with $?"
sync
poweroff -f
sleep 60
"""


class VmUnavailableError(RuntimeError):
    """QEMU, a readable kernel image or the needed kernel modules are missing."""


@dataclass(frozen=True)
class VmResult:
    """Outcome of one :func:`run_in_vm`.

    ``returncode``: the guest command's exit code (-1: no end marker: timeout, guest failure or crash);
    ``output``: the command's output (between the markers; the whole console log if no begin marker);
    ``boot_s``: QEMU start -> begin marker (s, NaN if never seen); ``console``: the full serial log;
    ``wall_s``: QEMU start -> exit; ``timed_out``: the wall-clock timeout killed QEMU.
    """

    returncode: int
    output: str
    boot_s: float
    console: str = ""
    wall_s: float = float("nan")
    timed_out: bool = False


@dataclass(frozen=True)
class KernelInfo:
    """A bootable kernel: version, image path, modules dir."""

    version: str
    image: Path
    modules_dir: Path


# --- discovery ---------------------------------------------------------------------------------------


def _norm(name: str) -> str:
    return name.replace("-", "_")


def _module_name(relpath: str) -> str:
    base = relpath.rsplit("/", 1)[-1]
    return _norm(re.sub(r"\.ko(\.(xz|zst|gz))?$", "", base))


def _read_modules_dep(modules_dir: Path) -> dict[str, tuple[str, list[str]]]:
    """{module name: (relative path, [relative paths of its dependencies])} from ``modules.dep``."""
    out: dict[str, tuple[str, list[str]]] = {}
    text = (modules_dir / "modules.dep").read_text()
    for line in text.splitlines():
        if ":" not in line:
            continue
        path, _, deps = line.partition(":")
        out[_module_name(path)] = (path.strip(), deps.split())
    return out


def _builtin_modules(modules_dir: Path) -> set[str]:
    f = modules_dir / "modules.builtin"
    if not f.exists():
        return set()
    return {_module_name(line.strip()) for line in f.read_text().splitlines() if line.strip()}


def resolve_module_order(modules_dir: Path, wanted: tuple[str, ...] = MODULES) -> list[str]:
    """Relative paths of the modules to insmod, dependencies first; built-in modules are skipped.

    Raises :class:`VmUnavailableError` if a module is neither a loadable module nor built in.
    """
    deps = _read_modules_dep(modules_dir)
    builtin = _builtin_modules(modules_dir)
    order: list[str] = []
    seen: set[str] = set()

    def visit(name: str, stack: tuple[str, ...]) -> None:
        name = _norm(name)
        if name in seen:
            return
        if name in stack:
            raise VmUnavailableError(f"module dependency cycle: {' -> '.join((*stack, name))}")
        if name not in deps:
            if name in builtin:
                seen.add(name)
                return
            raise VmUnavailableError(f"kernel module {name} not found in {modules_dir}/modules.dep")
        path, dep_paths = deps[name]
        for d in dep_paths:
            visit(_module_name(d), (*stack, name))
        seen.add(name)
        order.append(path)

    for w in wanted:
        visit(w, ())
    return order


def _kernel_candidates() -> list[str]:
    running = platform.release()
    versions = sorted(
        (p.name.removeprefix("vmlinuz-") for p in Path("/boot").glob("vmlinuz-*")),
        key=lambda v: [int(x) if x.isdigit() else x for x in re.split(r"[.-]", v)],
        reverse=True,
    )
    return [running, *(v for v in versions if v != running)]


def find_kernel() -> KernelInfo:
    """The kernel to boot: the running one if its image and modules exist, else the newest in /boot with
    a readable image and the vcan/9p modules. Raises :class:`VmUnavailableError` with the reason."""
    reasons: list[str] = []
    for ver in _kernel_candidates():
        image = Path("/boot") / f"vmlinuz-{ver}"
        mods = Path("/lib/modules") / ver
        if not image.exists():
            continue
        if not os.access(image, os.R_OK):
            reasons.append(f"{image} not readable")
            continue
        if not (mods / "modules.dep").exists():
            reasons.append(f"no {mods}/modules.dep")
            continue
        try:
            resolve_module_order(mods)
        except VmUnavailableError as exc:
            reasons.append(str(exc))
            continue
        return KernelInfo(ver, image, mods)
    if not reasons:
        reasons.append("no kernel image /boot/vmlinuz-* (apt-get install linux-image-amd64)")
    raise VmUnavailableError("; ".join(reasons))


def find_busybox() -> Path:
    """A static busybox binary (``busybox-static``); raises :class:`VmUnavailableError` if none."""
    for c in BUSYBOX_CANDIDATES:
        p = Path(c)
        if p.is_file() and os.access(p, os.R_OK):
            try:
                out = subprocess.run(["file", "-b", str(p)], capture_output=True, text=True, timeout=10)
                if "dynamically linked" in out.stdout:
                    continue
            except (OSError, subprocess.SubprocessError):
                pass  # no `file`: trust it
            return p
    raise VmUnavailableError("no static busybox (apt-get install busybox-static)")


def vm_available() -> tuple[bool, str]:
    """(True, description) if a vcan VM can be booted here, else (False, why not)."""
    if platform.machine() not in ("x86_64", "AMD64"):
        return False, f"vcan VM needs an x86_64 host (this is {platform.machine()})"
    if shutil.which(QEMU_BINARY) is None:
        return False, f"no {QEMU_BINARY} (apt-get install qemu-system-x86)"
    try:
        k = find_kernel()
        find_busybox()
    except VmUnavailableError as exc:
        return False, str(exc)
    return True, f"{QEMU_BINARY} with kernel {k.version} ({k.image})"


# --- initramfs ---------------------------------------------------------------------------------------


class _Cpio:
    """A minimal writer of ``newc`` cpio archives (enough for an initramfs; no root needed for nodes)."""

    def __init__(self) -> None:
        self.buf = io.BytesIO()
        self.ino = 1

    def _entry(self, name: str, mode: int, data: bytes = b"", rdev: tuple[int, int] = (0, 0)) -> None:
        namez = name.encode() + b"\0"
        fields = (
            self.ino,
            mode,
            0,  # uid
            0,  # gid
            1,  # nlink
            0,  # mtime (reproducible)
            len(data),
            0,  # devmajor
            0,  # devminor
            rdev[0],
            rdev[1],
            len(namez),
            0,  # check
        )
        self.ino += 1
        hdr = b"070701" + b"".join(f"{v:08x}".encode() for v in fields)
        self.buf.write(hdr + namez)
        self.buf.write(b"\0" * (-(len(hdr) + len(namez)) % 4))
        self.buf.write(data)
        self.buf.write(b"\0" * (-len(data) % 4))

    def dir(self, name: str) -> None:
        self._entry(name, stat.S_IFDIR | 0o755)

    def file(self, name: str, data: bytes, mode: int = 0o644) -> None:
        self._entry(name, stat.S_IFREG | mode, data)

    def symlink(self, name: str, target: str) -> None:
        self._entry(name, stat.S_IFLNK | 0o777, target.encode())

    def chardev(self, name: str, major: int, minor: int) -> None:
        self._entry(name, stat.S_IFCHR | 0o600, rdev=(major, minor))

    def finish(self) -> bytes:
        self._entry("TRAILER!!!", 0)
        data = self.buf.getvalue()
        return data + b"\0" * (-len(data) % 512)


def _read_module(path: Path) -> bytes:
    """The ELF bytes of a kernel module, decompressing ``.xz``, ``.gz`` and ``.zst``."""
    raw = path.read_bytes()
    if path.name.endswith(".xz"):
        return lzma.decompress(raw)
    if path.name.endswith(".gz"):
        return gzip.decompress(raw)
    if path.name.endswith(".zst"):
        try:
            import zstandard

            return bytes(zstandard.ZstdDecompressor().decompress(raw, max_output_size=64 << 20))
        except ImportError:
            pass
        if shutil.which("zstd") is None:
            raise VmUnavailableError(f"{path} is zstd-compressed: install zstd (or python zstandard)")
        out = subprocess.run(["zstd", "-dc", str(path)], capture_output=True, check=True, timeout=60)
        return out.stdout
    return raw


def default_cache_dir() -> Path:
    """``<system temp dir>/wamrt-vcan-vm``."""
    return Path(tempfile.gettempdir()) / "wamrt-vcan-vm"


def build_initramfs(cache_dir: Path | str | None = None) -> Path:
    """Build (or reuse) the guest initramfs for the kernel :func:`find_kernel` picks; returns its path.

    Cached as ``<cache_dir>/initramfs-<kver>-<recipe hash>.cpio``; written atomically, so concurrent
    builders cannot see half a file.
    """
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    kernel = find_kernel()
    busybox = find_busybox()
    order = resolve_module_order(kernel.modules_dir)
    init = INIT_SCRIPT.replace("@TAG@", MOUNT_TAG).replace("@FAIL@", FAIL)
    bb_stat = busybox.stat()
    recipe = "\n".join(
        [RECIPE_VERSION, kernel.version, str(busybox), str(bb_stat.st_size), str(bb_stat.st_mtime), init]
        + [f"{p}:{(kernel.modules_dir / p).stat().st_mtime}" for p in order]
    )
    digest = hashlib.sha256(recipe.encode()).hexdigest()[:12]
    target = cache / f"initramfs-{kernel.version}-{digest}.cpio"
    if target.exists():
        return target
    cache.mkdir(parents=True, exist_ok=True)
    cpio = _Cpio()
    for d in ("bin", "dev", "proc", "sys", "modules", "host", "tmp"):
        cpio.dir(d)
    cpio.chardev("dev/console", 5, 1)
    cpio.chardev("dev/null", 1, 3)
    cpio.file("bin/busybox", busybox.read_bytes(), 0o755)
    cpio.symlink("bin/sh", "busybox")
    names: list[str] = []
    for rel in order:
        name = re.sub(r"\.(xz|zst|gz)$", "", rel.rsplit("/", 1)[-1])
        cpio.file(f"modules/{name}", _read_module(kernel.modules_dir / rel))
        names.append(name)
    cpio.file("modules/order", ("\n".join(names) + "\n").encode())
    cpio.file("init", init.encode(), 0o755)
    fd, tmp = tempfile.mkstemp(dir=cache, prefix=".initramfs-", suffix=".tmp")
    with os.fdopen(fd, "wb") as f:
        f.write(cpio.finish())
    os.replace(tmp, target)
    for stale in cache.glob(f"initramfs-{kernel.version}-*.cpio"):
        if stale != target:
            stale.unlink(missing_ok=True)  # an older recipe for this kernel
    return target


# --- running -----------------------------------------------------------------------------------------


def _job_script(command: list[str], cwd: str, token: str, env: dict[str, str]) -> str:
    venv_bin = os.path.join(cwd, ".venv", "bin")
    base_env = {
        "PATH": f"{venv_bin}:{GUEST_PATH}",
        "HOME": GUEST_TMP,
        "LANG": "C.UTF-8",
        "TMPDIR": GUEST_TMP,
        "PYTHONDONTWRITEBYTECODE": "1",
        "PYTHONUNBUFFERED": "1",
        "WAMRT_IN_VM": "1",
    }
    if os.path.isdir(venv_bin):
        base_env["VIRTUAL_ENV"] = os.path.dirname(venv_bin)
    base_env.update(env)
    exports = "\n".join(f"export {k}={shlex.quote(v)}" for k, v in base_env.items())
    return (
        "#!/bin/sh\n"
        f"{exports}\n"
        f"cd {shlex.quote(cwd)} || {{ echo '{END} {token} rc=126'; exit 126; }}\n"
        f"echo '{BEGIN} {token}'\n"
        f"{shlex.join(command)} </dev/null 2>&1\n"
        "rc=$?\n"
        f"echo '{END} {token} rc='$rc\n"
        "exit $rc\n"
    )


def qemu_command(
    kernel: KernelInfo, initramfs: Path, job_path: str, memory_mb: int = 1024, smp: int = 1
) -> list[str]:
    """The QEMU argv: TCG (never KVM) with an instruction-counted clock (:data:`ICOUNT`), ``smp`` CPUs, no
    default devices, serial console on stdio, host root over 9p (read-only)."""
    append = " ".join(
        [
            "console=ttyS0",
            "quiet",
            "loglevel=1",
            "panic=-1",
            "mitigations=off",
            "random.trust_cpu=on",
            "rdinit=/init",
            f"wamrt.job={job_path}",
        ]
    )
    return [
        QEMU_BINARY,
        "-accel",
        "tcg",
        "-icount",
        ICOUNT,
        "-cpu",
        "max",
        "-m",
        str(memory_mb),
        "-smp",
        str(smp),
        "-no-reboot",
        "-nodefaults",
        "-display",
        "none",
        "-serial",
        "stdio",
        "-kernel",
        str(kernel.image),
        "-initrd",
        str(initramfs),
        "-append",
        append,
        "-virtfs",
        f"local,path=/,mount_tag={MOUNT_TAG},security_model=passthrough,readonly=on,multidevs=remap",
    ]


def run_in_vm(
    command: list[str],
    timeout_s: float,
    cwd: str,
    *,
    env: dict[str, str] | None = None,
    cache_dir: Path | str | None = None,
    smp: int = 1,
) -> VmResult:
    """Boot the guest, run ``command`` in a chroot of the host root (from ``cwd``, with ``cwd/.venv/bin``
    first on PATH) next to a live ``vcan0``, and return its exit code and output.

    ``timeout_s`` bounds the whole run (boot included): QEMU is killed after it (``returncode`` -1,
    ``timed_out``). Raises :class:`VmUnavailableError` if the VM cannot be built.
    """
    kernel = find_kernel()
    cache = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    initramfs = build_initramfs(cache)
    token = secrets.token_hex(8)
    jobs = cache / "jobs"
    jobs.mkdir(parents=True, exist_ok=True)
    job_dir = Path(tempfile.mkdtemp(dir=jobs, prefix="job-"))
    job = job_dir / "job.sh"
    job.write_text(_job_script(command, os.path.abspath(cwd), token, env or {}))
    job.chmod(0o644)
    job_dir.chmod(0o755)
    argv = qemu_command(kernel, initramfs, str(job.resolve()), smp=smp)
    lines: list[str] = []
    t_begin: list[float] = []
    t0 = time.monotonic()
    proc = subprocess.Popen(argv, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)

    def reader() -> None:
        assert proc.stdout is not None
        for raw in proc.stdout:
            line = raw.decode("utf-8", "replace").rstrip("\r\n").replace("\r", "")
            if not t_begin and line.strip() == f"{BEGIN} {token}":
                t_begin.append(time.monotonic() - t0)
            lines.append(line)

    th = threading.Thread(target=reader, daemon=True)
    th.start()
    timed_out = False
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        timed_out = True
        proc.kill()
        proc.wait(10)
    finally:
        th.join(10)
        shutil.rmtree(job_dir, ignore_errors=True)
    wall = time.monotonic() - t0
    console = "\n".join(lines)
    rc = -1
    begin_i: int | None = None
    end_i: int | None = None
    end_re = re.compile(rf"{END} {token} rc=(\d+)")
    for i, line in enumerate(lines):
        if begin_i is None and line.strip() == f"{BEGIN} {token}":
            begin_i = i
        m = end_re.search(line)
        if m:
            end_i = i
            rc = int(m.group(1))
    if begin_i is not None:
        output = "\n".join(lines[begin_i + 1 : end_i if end_i is not None else len(lines)])
    else:
        output = console
    return VmResult(
        returncode=rc,
        output=output,
        boot_s=t_begin[0] if t_begin else float("nan"),
        console=console,
        wall_s=wall,
        timed_out=timed_out,
    )


if __name__ == "__main__":  # manual check: python tests/vcan/vm.py [command...]
    import sys

    ok, why = vm_available()
    print(why)
    if ok:
        cmd = sys.argv[1:] or ["sh", "-c", "uname -a; ip -d link show vcan0"]
        r = run_in_vm(cmd, 180.0, os.getcwd(), smp=int(os.environ.get("WAMRT_VM_SMP", "1")))
        print(r.output)
        print(f"rc={r.returncode} boot_s={r.boot_s:.1f} wall_s={r.wall_s:.1f} timed_out={r.timed_out}")
        if r.returncode != 0:
            print("--- console ---")
            print(r.console)
        raise SystemExit(0 if r.returncode == 0 else 1)
