"""Every snippet of docs/libraries.md runs as written (tiny budgets), each skipped with its reason
when its optional library is not installed (the ``# needs: MODULE`` line of the snippet)."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

PAGE = Path(__file__).resolve().parents[2] / "docs" / "libraries.md"
ROOT = PAGE.parents[1]


def snippets() -> list[tuple[str, str, str]]:
    """``(section, needed module, code)`` of every ``python`` block of the page."""
    text = PAGE.read_text()
    out, section = [], ""
    for m in re.finditer(r"^## ([^\n]+)$|^```python\n(.*?)^```", text, flags=re.M | re.S):
        if m.group(1):
            section = m.group(1)
            continue
        code = m.group(2)
        need = re.match(r"# needs: (\S+)", code)
        assert need, f"snippet in {section!r} lacks its '# needs: MODULE' line"
        out.append((section, need.group(1), code))
    return out


SNIPPETS = snippets()


def test_every_library_of_the_issue_has_a_snippet():
    sections = " ".join(s for s, _, _ in SNIPPETS)
    for name in ("Stable-Baselines3", "CleanRL", "TorchRL", "BenchMARL", "RLlib", "supersuit"):
        assert name in sections


@pytest.mark.parametrize(
    "section,need,code",
    SNIPPETS,
    ids=[f"{i}-{s.split(':')[0].split()[0]}" for i, (s, _, _) in enumerate(SNIPPETS)],
)
def test_snippet_runs(section, need, code, monkeypatch, tmp_path):
    try:
        found = importlib.util.find_spec(need) is not None
    except ModuleNotFoundError:
        found = False
    if not found:
        pytest.skip(f"{need} is not installed (pip install -e '.[...]', docs/libraries.md)")
    (tmp_path / "configs").symlink_to(ROOT / "configs")  # the snippets name configs/ as in the repo
    monkeypatch.chdir(tmp_path)  # what they write (BenchMARL's run folder) stays out of the repository
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path))
    exec(compile(code, f"docs/libraries.md: {section}", "exec"), {"__name__": "__snippet__"})


def test_no_extra_requires_a_package_that_pins_its_own_torch():
    """``pip install -e '.[EXTRA]'`` keeps the user's torch: no extra lists torchvision or
    BenchMARL (whose torchvision requirement pins one exact torch; setup.sh installs it
    ``--no-deps``), and none constrains torch itself (measured: ``pip install --dry-run`` of every
    extra over torch 2.13.0+cpu plans no torch change)."""
    import tomllib

    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]
    names = {
        e: [re.split(r"[<>=!~\[; ]", r, maxsplit=1)[0].lower() for r in reqs] for e, reqs in extras.items()
    }
    for extra, reqs in names.items():
        assert not {"torch", "torchvision", "benchmarl"} & set(reqs), (extra, reqs)
    assert {"tensorboard", "wandb", "benchmarl", "torchrl"} <= set(extras)
    setup = (ROOT / "setup.sh").read_text()
    assert '--no-deps "benchmarl>=1.5,<1.6"' in setup and "tensorboard" in setup
