"""Entry point for multi-process training: ``torchrun --nproc_per_node N -m dcdp_capture.difuse.train ...``.

It takes exactly the options of ``dcdp train`` (it runs that command through the ``dcdp`` root,
so user errors still end in one sentence and exit code 2). Each process reads torchrun's
RANK / WORLD_SIZE / LOCAL_RANK and joins the process group (distributed.py); ``--batch``
is per process, so the global batch is N × --batch. ``python -m dcdp_capture.difuse.train``
without torchrun is the same as ``dcdp train``.
"""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> None:
    from ..cli import cli
    from .distributed import cleanup

    try:
        cli.main(args=["train", *(sys.argv[1:] if argv is None else argv)], prog_name="dcdp")
    finally:
        cleanup()


if __name__ == "__main__":
    main()
