"""Execute the tutorial notebook cell by cell, print each cell's wall time, fail naming the cell.

Usage (from the repository root, after ``pip install -e ".[docs]"``)::

    python docs/run_tutorial.py [docs/tutorial.md] [--save executed.ipynb] [--timeout 600]

The notebook (a Jupytext MyST Markdown file) is read with jupytext and run with nbclient in a fresh
python3 kernel whose working directory is the notebook's folder (as MyST-NB runs it in the docs
build).  A failing cell stops the run with exit code 1 and a message naming the notebook, the
cell's number and its line in the file, its first source line and the error.  ``--save`` writes the
executed notebook (with outputs and per-cell times in the cells' metadata).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path


def _cell_lines(text: str) -> list[int]:
    """Line numbers (1-based) of the ``{code-cell}`` fences in a MyST notebook, in order."""
    return [i + 1 for i, line in enumerate(text.splitlines()) if line.lstrip().startswith("```{code-cell}")]


def run(path: Path, timeout: int = 600, save: Path | None = None) -> int:
    """Execute the notebook at ``path``; return 0 when every cell ran, 1 (after a report) otherwise."""
    import jupytext
    from nbclient import NotebookClient
    from nbclient.exceptions import CellExecutionError, CellTimeoutError

    text = path.read_text(encoding="utf-8")
    nb = jupytext.reads(text, fmt="md:myst")
    lines = _cell_lines(text)
    code = [c for c in nb.cells if c.cell_type == "code"]
    client = NotebookClient(nb, timeout=timeout, kernel_name="python3",
                            resources={"metadata": {"path": str(path.parent.resolve())}})
    total0 = time.perf_counter()
    times: list[tuple[int, float, str]] = []
    print(f"{path}: {len(code)} code cells", flush=True)
    with client.setup_kernel():
        for k, cell in enumerate(code, 1):
            first = next((ln for ln in cell.source.splitlines() if ln.strip() and not ln.startswith("#")),
                         cell.source.splitlines()[0] if cell.source else "")
            where = f"{path}: cell {k} (line {lines[k - 1] if k - 1 < len(lines) else '?'}: {first.strip()[:70]!r})"
            t0 = time.perf_counter()
            try:
                client.execute_cell(cell, nb.cells.index(cell))
            except (CellExecutionError, CellTimeoutError) as e:
                dt = time.perf_counter() - t0
                print(f"\nFAILED {where} after {dt:.1f} s:\n{e}", file=sys.stderr, flush=True)
                return 1
            dt = time.perf_counter() - t0
            cell.metadata["execution_wall_s"] = round(dt, 2)
            times.append((k, dt, first.strip()[:60]))
            print(f"  cell {k:2d}  {dt:6.1f} s  {first.strip()[:60]}", flush=True)
    total = time.perf_counter() - total0
    print(f"{path}: all {len(code)} cells ran in {total:.1f} s (kernel start included)", flush=True)
    if save is not None:
        import nbformat
        save.parent.mkdir(parents=True, exist_ok=True)
        nbformat.write(nb, str(save))
        print(f"executed notebook: {save}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Command line: see the module docstring."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("notebook", nargs="?", default=str(Path(__file__).with_name("tutorial.md")))
    ap.add_argument("--timeout", type=int, default=600, help="seconds allowed per cell")
    ap.add_argument("--save", type=Path, default=None, help="write the executed notebook here (.ipynb)")
    a = ap.parse_args(argv)
    return run(Path(a.notebook), timeout=a.timeout, save=a.save)


if __name__ == "__main__":
    sys.exit(main())
