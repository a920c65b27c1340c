"""Makes reward checkpoints from their recipes (``models/recipes/<checkpoint>.yaml``; format in docs/recipes.md).

Each recipe's ``sonographer`` commands (record the demonstrations, train one network per seed, ensemble,
calibrate; :mod:`sonographer.models.recipe`) run in a work folder outside the repository, then the
checkpoint and its JSON reports are copied into the output folder (default models/checkpoints/).  A step
whose outputs exist is skipped, so an interrupted run resumes where it stopped.  Usage::

    python scripts/make_checkpoint.py models/recipes/mi_gpsr_vessel.yaml        # one checkpoint
    python scripts/make_checkpoint.py --all                                     # every recipe
    python scripts/make_checkpoint.py --all --dry-run                           # print the commands only

``--work DIR`` holds one work folder per checkpoint, DIR/<checkpoint> (default
``$XDG_CACHE_HOME/sonographer/recipes``, else ``~/.cache/sonographer/recipes``).  Exit status: 0 when every
recipe is made, 2 for a bad recipe or arguments, else the failed command's status.
"""

import argparse
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Callable, TextIO

REPOSITORY = Path(__file__).resolve().parents[1]
RECIPES = REPOSITORY / "models" / "recipes"
CHECKPOINTS = REPOSITORY / "models" / "checkpoints"


def default_work_root() -> Path:
    """``$XDG_CACHE_HOME/sonographer/recipes`` (``~/.cache`` when unset): the work folders' parent."""
    cache = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(cache) / "sonographer" / "recipes"


def run_step(step, cwd: Path) -> int:
    """Runs one recipe step's ``sonographer`` command in ``cwd`` with this interpreter
    (``python -m sonographer``), one BLAS thread; returns its exit status."""
    env = dict(os.environ)
    env.setdefault("OMP_NUM_THREADS", "1")
    env.setdefault("MKL_NUM_THREADS", "1")
    return subprocess.run([sys.executable, "-m", "sonographer", *step.argv[1:]], cwd=cwd, env=env).returncode


def copy_atomically(source: Path, target: Path) -> None:
    """Copies ``source`` to ``target`` through a temporary file in the target's folder and a rename."""
    target.parent.mkdir(parents=True, exist_ok=True)
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.")
    try:
        with os.fdopen(handle, "wb") as out:
            out.write(source.read_bytes())
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def make(recipe_path: Path, work: Path, out_dir: Path, dry_run: bool, runner: Callable, stdout: TextIO) -> int:
    """Makes (or with ``dry_run`` prints the commands of) one recipe; returns an exit status."""
    from sonographer.models.recipe import install_files, installed, load_recipe, plan

    recipe = load_recipe(recipe_path)
    work = work / recipe.checkpoint
    steps = plan(recipe, work)
    copies = [(work / source, out_dir / target) for source, target in install_files(recipe)]
    install_done = all(step.done for step in steps) and installed(recipe, work, out_dir)
    print(f"# {recipe.checkpoint} ({recipe_path}): work folder {work}, output folder {out_dir}", file=stdout)
    if dry_run:
        print(f"mkdir -p {shlex.quote(str(work))} && cd {shlex.quote(str(work))}", file=stdout)
        for step in steps:
            print(("# done: " if step.done else "") + shlex.join(step.argv), file=stdout)
        for source, target in copies:
            print(("# done: " if install_done else "") + shlex.join(["cp", str(source), str(target)]), file=stdout)
        return 0
    work.mkdir(parents=True, exist_ok=True)
    for k, step in enumerate(steps, 1):
        label = f"[{recipe.checkpoint} {k}/{len(steps)}]"
        if step.done:
            print(f"{label} done: {shlex.join(step.argv)}", file=stdout, flush=True)
            continue
        print(f"{label} {shlex.join(step.argv)}", file=stdout, flush=True)
        start = time.monotonic()
        status = runner(step, work)
        if status != 0:
            print(f"make_checkpoint: error: {recipe.checkpoint} step {k} ({step.kind}) failed with exit status "
                  f"{status}; fix it and run again to resume", file=sys.stderr)
            return status
        missing = [o for o in step.outputs if not (work / o).exists()]
        if missing:
            print(f"make_checkpoint: error: {recipe.checkpoint} step {k} ({step.kind}) did not write "
                  f"{', '.join(missing)}", file=sys.stderr)
            return 1
        print(f"{label} finished in {time.monotonic() - start:.0f} s", file=stdout, flush=True)
    if install_done:
        print(f"[{recipe.checkpoint}] {out_dir} already holds this work folder's checkpoint and reports",
              file=stdout)
        return 0
    for source, target in copies:
        copy_atomically(source, target)
        print(f"[{recipe.checkpoint}] wrote {target}", file=stdout, flush=True)
    return 0


def main(argv: list[str] | None = None, runner: Callable = run_step, stdout: TextIO | None = None) -> int:
    """The command line (see the module docstring); ``runner(step, cwd) -> status`` runs one step."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("recipes", nargs="*", type=Path, metavar="RECIPE", help="recipe YAML files")
    parser.add_argument("--all", action="store_true", help=f"every recipe in {RECIPES.relative_to(REPOSITORY)}/")
    parser.add_argument("--work", type=Path, default=None, metavar="DIR",
                        help="parent of the work folders, one per checkpoint (default: "
                             "$XDG_CACHE_HOME/sonographer/recipes or ~/.cache/sonographer/recipes)")
    parser.add_argument("--out", type=Path, default=CHECKPOINTS, metavar="DIR",
                        help="where the checkpoints and their reports go (default: models/checkpoints)")
    parser.add_argument("--dry-run", action="store_true", help="print the commands (those done as comments)")
    args = parser.parse_args(argv)
    stdout = stdout or sys.stdout
    if args.all == bool(args.recipes):
        parser.error("give recipe files or --all, not both or neither")
    recipes = sorted(RECIPES.glob("*.yaml")) if args.all else args.recipes
    work = (args.work or default_work_root()).expanduser().resolve()
    out_dir = args.out.expanduser().resolve()
    from sonographer.errors import SonographerError

    for path in recipes:
        try:
            status = make(path, work, out_dir, args.dry_run, runner, stdout)
        except SonographerError as error:
            print(f"make_checkpoint: error: {error}", file=sys.stderr)
            return 2
        if status != 0:
            return status
    return 0


if __name__ == "__main__":
    sys.exit(main())
