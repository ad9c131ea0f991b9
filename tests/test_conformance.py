"""Our four environments against stable-worldmodel's own code (the benchmark's definition).

Never skipped: stable-worldmodel is a test dependency that `make` installs. Per env,
20 sequences x 100 steps from the same start states, random actions within bounds
and contact-heavy ones (walls, borders, the door, the block pushed into the board
edge, an agent leaving the board, a flailing arm, a gripper pressed on the table).
"""

import pytest

from qantara.envs import conformance

# Cube's frames cost ~0.3 s each at the original look: compare every 10th sequence's
FRAMES_EVERY = {"tworoom": 1, "pusht": 1, "reacher": 1, "cube": 10}


@pytest.fixture(scope="module", params=conformance.ENVS)
def compared(request):
    name = request.param
    seqs = conformance.run(name, sequences=20, steps=100, frames_every=FRAMES_EVERY[name])
    return name, seqs, conformance.summary(seqs)


def test_the_oracle_is_stable_worldmodels_installed_code():
    assert conformance.root() is not None, "make installs stable-worldmodel 0.1.1 (--no-deps)"
    module = conformance.load("envs.two_room.env")
    assert module.__file__.startswith(str(conformance.root()))


def test_states_stay_within_a_thousandth_of_the_benchmarks(compared):
    name, seqs, s = compared
    assert s["sequences"] == 20 and set(s["kinds"]) == set(conformance.KINDS[name])
    assert s["max_state_divergence"] <= 1e-3, s


def test_success_flags_are_the_benchmarks_and_some_episodes_succeed(compared):
    name, seqs, s = compared
    assert s["success_mismatches"] == 0, s
    assert s["successes_benchmark"] >= 5, s  # the goal-ahead half reaches its goals


def test_frames_look_as_the_benchmarks_at_224_and_64_px(compared):
    name, seqs, s = compared
    assert s["frames_compared"] >= 2
    for size in ("224", "64"):
        assert s["frame_mean_abs_diff_max"][size] < 2.0, s


def test_full_length_sequences_are_compared(compared):
    name, seqs, s = compared
    # the unrelated-goal half runs all 100 steps unless the benchmark itself ends it
    long = [q for q in seqs[::2] if not any(q.theirs_success)]
    assert long and all(len(q.divergence) == 100 for q in long)
