"""The evaluation table of `run` and `evaluate`: readable cells, block causes on their own line."""

import io

import pytest
from rich.console import Console

from grasptune.console import blocked_note, success_cells, success_table
from grasptune.evaluation.trials import summarise
from grasptune.workflow.commands import _summary_tables


def picks(reasons: list[str], causes: dict[int, str] | None = None) -> list[dict]:
    """Trial records with these pick outcomes; ``causes`` gives blocked trials their cause."""
    causes = causes or {}
    return [
        {
            "trial": i,
            "success": reason == "held",
            "any_success": reason == "held",
            "reason": reason,
            "blocked_by": causes.get(i, ""),
        }
        for i, reason in enumerate(reasons)
    ]


def demo_like_summary(ceiling_k: int = 4) -> dict:
    """The mustard bottle demo's outcome mix at `ac66acf`: 6 held, 20 dropped, 2 missed, 2
    blocked by two causes."""
    reasons = ["held"] * 6 + ["dropped"] * 20 + ["missed"] * 2 + ["blocked"] * 2
    summary = summarise(picks(reasons, {28: "object_grasp", 29: "decomposition"}), 0.0)
    return {**summary, "ceiling_k": ceiling_k}


def whole_table(text: str) -> bool:
    """Whether every line of the rendered table ends with its right border (none was cut)."""
    rows = [line.rstrip() for line in text.splitlines() if line[:1] in "┏┃┡│└"]
    return bool(rows) and all(line[-1] in "┓┃┩│┘" for line in rows)


def test_failures_are_listed_most_frequent_first_without_the_block_causes():
    cells = success_cells(demo_like_summary())
    assert cells[:4] == ["20% (6/30)", "10%–37%", "6/30", "0"]
    assert cells[4] == "dropped 20, blocked 2, missed 2"


def test_the_block_causes_get_a_line_of_their_own():
    note = blocked_note(demo_like_summary())
    assert note == (
        "blocked 2: decomposition artefact (the true mesh is free) 1, object at the grasp 1"
    )
    assert blocked_note(summarise(picks(["held", "dropped"]), 0.0)) is None
    # an unknown cause is shown as recorded
    unknown = summarise(picks(["blocked"], {0: "wrist_camera"}), 0.0)
    assert blocked_note(unknown) == "blocked 1: wrist_camera 1"


def test_the_run_summary_fits_an_80_column_terminal_without_cutting_words():
    evaluation = {
        "trials": 30,
        "object": "examples/006_mustard_bottle.obj",
        "before": demo_like_summary(),
        "after": demo_like_summary(),
        "physics": "perturbed",
        "paired": {"gains": 0, "losses": 0, "p_value": 1.0},
    }
    summary = {
        "object": "006_mustard_bottle",
        "files": {"report": "report.html"},
        "stages": {},
        "evaluation": evaluation,
        "wall_s": 300.0,
    }
    out = io.StringIO()
    _summary_tables(summary, Console(file=out, width=80, color_system=None))
    text = out.getvalue()
    assert "…" not in text and whole_table(text)  # rich crops lines at 80: look at borders
    flat = " ".join(text.split())
    assert "one of K = 4 more candidates" in flat  # the ceiling's K, once, in the caption
    # a reason and its count stay on one line; the lines break between reasons
    assert "dropped 20," in text and "blocked 2" in text and "missed 2" in text
    assert "base: blocked 2: decomposition artefact (the true mesh is free) 1" in flat
    assert "McNemar exact p = 1" in flat


def test_the_evaluate_table_names_each_object_and_its_ceiling_once():
    rows = [("box", demo_like_summary()), ("can", demo_like_summary())]
    out = io.StringIO()
    Console(file=out, width=80, color_system=None).print(success_table("t", "object", rows))
    flat = " ".join(out.getvalue().split())
    assert flat.count("K = 4") == 1 and "box" in flat and "can" in flat
    assert "…" not in out.getvalue()


@pytest.mark.parametrize("width", [40, 60, 80, 120])
def test_a_long_object_name_folds_and_nothing_is_cut_at_any_width(width):
    long_name = "052_extra_large_clamp_scan"
    rows = [("006_mustard_bottle", demo_like_summary()), (long_name, demo_like_summary())]
    out = io.StringIO()
    Console(file=out, width=width, color_system=None).print(
        success_table("t", "object", rows, width=width)
    )
    text = out.getvalue()
    assert whole_table(text) and "…" not in text
    names = "".join(line.split("│")[1].strip() for line in text.splitlines() if "│" in line)
    assert long_name in names and "006_mustard_bottle" in names
    if width >= 80:  # room for the whole of an 18-character name and "dropped 20," on a line
        assert "│ 006_mustard_bottle" in text and "dropped 20," in text


def test_where_there_is_room_names_and_failures_stay_on_one_line():
    rows = [("base (before)", demo_like_summary()), ("fine-tuned (after)", demo_like_summary())]
    out = io.StringIO()
    Console(file=out, width=100, color_system=None).print(
        success_table("t", "model", rows, width=100)
    )
    text = out.getvalue()
    assert whole_table(text)
    assert "│ base (before)" in text and "│ fine-tuned (after)" in text
    assert "dropped 20, blocked 2, missed 2" in text


@pytest.mark.parametrize("name", ["SIGINT", "SIGTERM"])
def test_a_ctrl_c_that_code_swallows_is_raised_after_the_held_block(name):
    """trimesh's optional imports catch BaseException; a Ctrl-C (or a SIGTERM) held meanwhile
    is not lost."""
    import os
    import signal

    from grasptune.console import interrupts_held

    number = getattr(signal, name)
    before = signal.getsignal(number)
    reached_the_end = False
    with pytest.raises(KeyboardInterrupt):
        with interrupts_held():
            try:
                os.kill(os.getpid(), number)
            except BaseException:  # what trimesh's lazy imports do
                pass
            reached_the_end = True
    assert reached_the_end
    assert signal.getsignal(number) is before
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with interrupts_held():  # nothing received: nothing raised
        pass
