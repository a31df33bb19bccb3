"""The command line of a stored set kept as a folder of runs with a README rendered from them (the plant
ablation, the compensation's reach): ``python -m MODULE [--run] DIR`` regenerates the runs with ``--run``,
then renders the README and the table from what is stored, writing nothing unless both render."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Callable
from pathlib import Path


def main(
    prog: str,
    argv: list[str] | None,
    regenerate: Callable[[Path, str], None],
    readme: Callable[[Path], str],
    render: Callable[[Path], str],
) -> int:
    """Run ``prog``'s command line (``argv``, default ``sys.argv[1:]``): exit 2 with one line on stderr for
    a bad usage or a set that cannot be rendered; else write ``DIR/README.md`` and print the table.
    ``regenerate(DIR, wamrt)`` runs the set's commands with the ``wamrt`` beside this interpreter."""
    args = sys.argv[1:] if argv is None else argv
    run = "--run" in args
    rest = [a for a in args if a != "--run"]
    name = prog.rsplit(".", 1)[-1]
    if len(rest) != 1:
        print(f"usage: python -m {prog} [--run] DIR", file=sys.stderr)
        return 2
    root = Path(rest[0])
    try:
        if run:
            regenerate(root, str(Path(sys.executable).with_name("wamrt")))
        page, table = readme(root), render(root)  # both before anything is written
    except (OSError, ValueError, KeyError, subprocess.CalledProcessError) as e:
        print(f"{name}: cannot render {root}: {e!r}", file=sys.stderr)
        return 2
    (root / "README.md").write_text(page)
    print(table, end="")
    return 0
