"""The documentation's examples run (README.md and docs/): tests/docs_examples.py says how."""

from __future__ import annotations

import pytest

from docs_examples import ROOT, blocks, console_commands, output_matches, pages, run_page


@pytest.mark.parametrize("page", pages(), ids=lambda p: str(p.relative_to(ROOT)))
def test_the_page_s_examples_run(page, tmp_path):
    failures = run_page(page, tmp_path)
    assert not failures, "\n\n".join(failures)


def test_the_runner_reads_blocks_titles_and_skips():
    text = ("Intro\n\n```toml title=\"a.toml\"\nx = 1\n```\n\n> **Not run by the tests:** needs a cluster\n\n"
            "```console\n$ dask-scheduler\n```\n\n```console\n$ echo hi\nhi\n$ printf 'a\\nb\\nc\\n'\na\n...\n```\n")
    bs = blocks(text)
    assert [(b.lang, b.title, b.skip) for b in bs] == [("toml", "a.toml", None), ("console", None, "needs a cluster"),
                                                      ("console", None, None)]
    assert console_commands(bs[2].text) == [("echo hi", ["hi"]), ("printf 'a\\nb\\nc\\n'", ["a", "..."])]


@pytest.mark.parametrize("expected, got, ok", [
    (["a", "b"], ["a", "b"], True),
    (["a", "b"], ["a", "c"], False),
    (["a", "..."], ["a", "b", "c"], True),
    (["...", "c"], ["a", "b", "c"], True),
    (["x ... z"], ["x 12 y z"], True),
    (["x ... z"], ["x 12 y"], False),
    (["a"], ["a", "b"], False),
])
def test_output_matching(expected, got, ok):
    assert output_matches(expected, got) is ok
