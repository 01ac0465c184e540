"""The KSOM model cache (issue 14): the configured map is polished after training
(ksom.training.polish), the paper-literal law gets the paper's training alone,
each cached under its own name; `rig run` picks the one its law needs."""
import argparse

from rigtools.models import ensure_model, model_path
from rigtools.orchestration import launcher


def header(path) -> str:
    return path.read_bytes()[:2000].decode("latin-1")


def test_the_paper_map_is_its_own_model_trained_without_the_polish():
    configured, paper = model_path("powercube7"), model_path("powercube7", paper=True)
    assert configured != paper and "-min-norm-paper-" in paper.name
    assert "\npolish: true\n" in header(ensure_model("powercube7", lambda _text: None))
    assert "\npolish: false\n" in header(ensure_model("powercube7", lambda _text: None, paper=True))


def test_rig_run_gives_the_paper_literal_law_the_papers_map(tmp_path):
    parser = argparse.ArgumentParser()
    launcher.add_arguments(parser)
    quiet = lambda _text: None  # noqa: E731
    run = lambda *flags: launcher.model_for_run(parser.parse_args(["--rig", "powercube7", *flags]), quiet)  # noqa: E731
    assert run("--law", "ksom") == model_path("powercube7")
    assert run("--law", "ksom", "--ksom-paper") == model_path("powercube7", paper=True)
    assert run("--law", "ksom", "--ksom-paper", "--model", str(tmp_path / "m.ksom")) == tmp_path / "m.ksom"
    assert run("--law", "ibvs-global") is None
