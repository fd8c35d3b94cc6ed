"""Every command's help shows examples that use its real options (a renamed option cannot leave a stale example)."""

from __future__ import annotations

import shlex

import click

from dcdp_capture.cli import cli


def _commands(group: click.Group, ctx: click.Context, prefix: tuple[str, ...] = ()):
    for name in group.list_commands(ctx):
        cmd = group.get_command(ctx, name)
        if isinstance(cmd, click.Group):
            yield from _commands(cmd, ctx, prefix + (name,))
        else:
            yield prefix + (name,), cmd


def _examples(cmd: click.Command) -> list[list[str]]:
    text = (cmd.help or "").split("Example:", 1)
    if len(text) < 2:
        return []
    lines = [ln.split("#")[0].strip() for ln in text[1].splitlines()]
    return [shlex.split(ln) for ln in lines if ln.startswith("dcdp ")]


def test_the_pipeline_commands_have_examples_with_their_own_options():
    ctx = click.Context(cli)
    found = {path: cmd for path, cmd in _commands(cli, ctx)}
    for path in [("session", "new"), ("simulate",), ("capture",), ("calibrate",), ("rectify",), ("build-gt",), ("train",), ("eval",),
                 ("predict",), ("disparity",)]:
        assert _examples(found[path]), f"dcdp {' '.join(path)} --help has no example"
    checked = 0
    for path, cmd in found.items():
        names = {opt for p in cmd.params for opt in getattr(p, "opts", []) + getattr(p, "secondary_opts", [])}
        for words in _examples(cmd):
            assert tuple(words[1 : 1 + len(path)]) == path, (path, words)
            unknown = [w for w in words if w.startswith("--") and w.split("=")[0] not in names]
            assert not unknown, f"dcdp {' '.join(path)}: the example uses {unknown}"
            checked += 1
    assert checked >= 15
