"""A plug-in law's report and figures carry its own framing: no paper's subtitle, no metres,
unless the law declares them; and no "compiling the kernel" for a law without one."""

import re

import pytest

from zenform.agents.scenario import load_scenario
from zenform.runtime.engine.factory import warm_kernel_cache
from zenform.runtime.studies.report import build_report

from ...conftest import ROOT

CONSENSUS = ROOT / "scenarios" / "consensus.toml"


@pytest.fixture(scope="module")
def consensus_run(tmp_path_factory):
    from zenform.api import simulate

    out = tmp_path_factory.mktemp("consensus") / "run"
    simulate(CONSENSUS, out=out, overrides=["time.duration=2.0"], figures=False)
    return out


def test_a_plug_in_laws_report_has_no_paper_subtitle_and_no_metres(consensus_run):
    page = build_report(consensus_run)
    subtitle = re.search(r'<p class="sub">([^<]*)</p>', page)[1]
    assert "Yue" not in subtitle and subtitle.startswith("Written ")
    assert "Mean abs error after convergence<" in page and "(m)" not in page


def test_the_papers_report_names_its_paper(tmp_path, paper_path):
    from zenform.api import simulate

    simulate(paper_path, out=tmp_path / "run", overrides=["time.duration=0.2"], figures=False)
    subtitle = re.search(r'<p class="sub">([^<]*)</p>', build_report(tmp_path / "run"))[1]
    assert "Yue et al." in subtitle


def test_a_law_without_a_kernel_is_not_said_to_compile_one():
    said: list[str] = []
    warm_kernel_cache(None, load_scenario(CONSENSUS, []), said.append)
    assert said == []
