"""Learning against a learned opponent: the opponent vector environment steps exactly as the two-agent
environment driven by hand with the opponent's answers, and the self-play sweep alternates its
learners, each against the other's latest policy, and keeps finished rounds."""

import json

import numpy as np
import pytest

from lanechange_mpc import parallel_env
from lanechange_mpc.opponent import OpponentVecEnv
from lanechange_mpc.sb3 import make_vec_env
from lanechange_mpc.self_play import main as self_play


class SteerFromObservation:
    """A deterministic opponent whose action depends on what it observes (so a wrong observation batch
    changes the trajectory); records the ``deterministic`` flags it was asked with."""

    def __init__(self) -> None:
        self.flags: list[bool] = []

    def predict(self, observations, deterministic=False):
        self.flags.append(deterministic)
        observations = np.asarray(observations, dtype=np.float64)
        return np.tanh(observations[..., :2] * [0.3, -2.0]).astype(np.float32), None


def learner_actions(step: int, n: int) -> np.ndarray:
    return np.stack([np.array([np.sin(0.3 * step + i), 0.2 * np.cos(0.7 * step - i)], dtype=np.float32) for i in range(n)])


def test_the_opponent_env_steps_like_the_two_agent_env_given_the_opponents_answers():
    n, steps = 2, 60  # past the first episodes' 50-step limit: autoresets included
    opponent = SteerFromObservation()
    vec = OpponentVecEnv(n, opponent, agent="tv")
    vec.seed(7)
    obs = vec.reset()
    by_hand = [parallel_env() for _ in range(n)]
    hand_obs = [env.reset(seed=7 + i)[0] for i, env in enumerate(by_hand)]
    np.testing.assert_array_equal(obs, np.stack([o["tv"] for o in hand_obs]))
    ends = 0
    for k in range(steps):
        actions = learner_actions(k, n)
        obs, rewards, dones, infos = vec.step(actions)
        for i, env in enumerate(by_hand):
            answer = SteerFromObservation().predict(hand_obs[i]["ev"])[0]
            o, r, term, trunc, _ = env.step({"tv": actions[i], "ev": answer})
            assert rewards[i] == np.float32(r["tv"])
            assert dones[i] == (term["tv"] or trunc["tv"])
            if dones[i]:
                ends += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o["tv"])
                assert infos[i]["TimeLimit.truncated"] == (trunc["tv"] and not term["tv"])
                o, _ = env.reset()
            else:
                assert "terminal_observation" not in infos[i]
            hand_obs[i] = o
            np.testing.assert_array_equal(obs[i], o["tv"])
    assert ends >= n and set(opponent.flags) == {True}


class RecurrentCounter:
    """A recurrent opponent in sb3-contrib's ``RecurrentPPO.predict`` form: its state counts the answers
    since each environment's episode started, and it steers by that count, so a state that is dropped or
    not restarted changes the trajectory. Records every question's state and episode starts."""

    def __init__(self) -> None:
        self.questions: list[tuple[object, np.ndarray]] = []

    def predict(self, observations, state=None, episode_start=None, deterministic=False):
        self.questions.append((None if state is None else state.copy(), np.array(episode_start)))
        n = len(observations)
        count = np.zeros(n) if state is None else state.copy()
        count[np.asarray(episode_start, dtype=bool)] = 0
        actions = np.stack([np.zeros(n), 0.01 * np.sin(count)], axis=1).astype(np.float32)
        return actions, count + 1


def test_a_recurrent_opponents_state_is_carried_and_restarts_with_each_episode():
    n = 2
    opponent = RecurrentCounter()
    vec = OpponentVecEnv(n, opponent, agent="ev")
    vec.seed(3)
    vec.reset()
    dones_before = np.ones(n, dtype=bool)  # the reset starts every episode
    returned = None
    ends = 0
    for k in range(70):  # past the first episodes' 50-step limit
        _, _, dones, _ = vec.step(learner_actions(k, n))
        state, episode_start = opponent.questions[-1]
        np.testing.assert_array_equal(episode_start, dones_before)
        if returned is None:
            assert state is None
        else:
            np.testing.assert_array_equal(state, returned)
        count = np.zeros(n) if state is None else state.copy()
        count[episode_start] = 0
        returned = count + 1
        dones_before = dones.copy()
        ends += int(dones.sum())
    assert ends >= n
    # Each environment's count is the steps of its running episode: restarted at every episode's first step.
    assert returned.max() <= 50
    # A reset restarts every environment and drops the state.
    vec.reset()
    vec.step(learner_actions(0, n))
    state, episode_start = opponent.questions[-1]
    assert state is None and episode_start.all()


def test_a_recurrent_ppo_opponent_drives_as_with_its_state_carried_by_hand():
    from sb3_contrib import RecurrentPPO

    from lanechange_mpc.sb3 import make_vec_env

    model = RecurrentPPO("MlpLstmPolicy", make_vec_env(1, agent="tv"), seed=0, policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})
    n, steps = 2, 60  # past the first episodes' 50-step limit: autoresets included
    vec = OpponentVecEnv(n, model, agent="ev")
    vec.seed(5)
    obs = vec.reset()
    by_hand = [parallel_env() for _ in range(n)]
    hand_obs = [env.reset(seed=5 + i)[0] for i, env in enumerate(by_hand)]
    # As SB3's evaluate_policy carries a recurrent policy's state; and, for contrast, never carried.
    state, episode_start = None, np.ones(n, dtype=bool)
    differs_without_state = False
    for k in range(steps):
        actions = learner_actions(k, n)
        tv_obs = np.stack([o["tv"] for o in hand_obs])
        answers, state = model.predict(tv_obs, state=state, episode_start=episode_start, deterministic=True)
        stateless, _ = model.predict(tv_obs, state=None, episode_start=np.ones(n, dtype=bool), deterministic=True)
        differs_without_state |= not np.array_equal(stateless, answers)
        obs, _, dones, _ = vec.step(actions)
        for i, env in enumerate(by_hand):
            o, _, term, trunc, _ = env.step({"ev": actions[i], "tv": answers[i]})
            assert dones[i] == (term["ev"] or trunc["ev"])
            if dones[i]:
                o, _ = env.reset()
            hand_obs[i] = o
            np.testing.assert_array_equal(obs[i], o["ev"])
        episode_start = dones
    assert differs_without_state, "the test needs a policy whose answers depend on its state"


def test_a_recurrent_agents_evaluation_carries_its_state_through_each_episode():
    from sb3_contrib import RecurrentPPO

    from lanechange_mpc.sb3 import make_vec_env
    from lanechange_mpc.training import evaluate_agent, evaluation_env

    model = RecurrentPPO("MlpLstmPolicy", make_vec_env(1), seed=1, policy_kwargs={"lstm_hidden_size": 8, "net_arch": [8]})
    (evaluated,) = evaluate_agent(model, "ev", [4], include_paper=False)
    env = evaluation_env("ev", "continuous", {})
    obs, _ = env.reset(options={"scenario_seed": 4})
    state, episode_start, done = None, np.ones(1, dtype=bool), False
    while not done:
        action, state = model.predict(obs[None], state=state, episode_start=episode_start, deterministic=True)
        obs, _, terminated, truncated, _ = env.step(action[0])
        episode_start, done = np.zeros(1, dtype=bool), terminated or truncated
    assert evaluated == env.unwrapped.episode_metrics()


def test_only_a_predict_naming_state_and_episode_start_is_asked_as_recurrent_and_a_new_policy_starts_afresh():
    from lanechange_mpc.policy_memory import PolicyMemory, takes_recurrent_state

    class Forwarding:
        """A wrapper whose ``**kwargs`` go on to a plain predict, which would refuse SB3's keywords."""

        def predict(self, observations, **kwargs):
            return SteerFromObservation().predict(observations, **kwargs)

    assert not takes_recurrent_state(Forwarding().predict)
    assert takes_recurrent_state(RecurrentCounter().predict)
    memory, observations = PolicyMemory(2), np.zeros((2, 5))
    first, second = RecurrentCounter(), RecurrentCounter()
    memory.answer(first, observations, True)
    memory.answer(first, observations, True)
    assert first.questions[-1][0] is not None and not first.questions[-1][1].any()
    memory.answer(second, observations, True)
    state, episode_start = second.questions[-1]
    assert state is None and episode_start.all()
    assert memory.answer(Forwarding(), observations, True).shape == (2, 2)


def test_the_opponent_env_refuses_an_opponent_without_predict_or_with_the_wrong_count_of_actions():
    with pytest.raises(TypeError, match="predict"):
        OpponentVecEnv(2, object())

    class OneAnswer:
        def predict(self, observations, deterministic=True):
            return np.zeros((1, 2), dtype=np.float32), None

    vec = OpponentVecEnv(2, OneAnswer())
    with pytest.raises(ValueError, match="no reset options"):
        vec.set_options({"scenario": "paper"})
    vec.reset()
    with pytest.raises(ValueError, match=r"shape \(1, 2\) for a batch of 2 observations of the TV; expected \(2, 2\)"):
        vec.step(np.zeros((2, 2), dtype=np.float32))


def test_a_self_play_sweep_alternates_the_learners_and_keeps_finished_rounds(tmp_path, monkeypatch):
    from stable_baselines3 import PPO

    from lanechange_mpc import self_play as module

    # Every opponent the learners meet, with a copy of its parameters at the time (the live model trains on).
    met = []

    def recording(num_envs, opponent, **kwargs):
        met.append({k: v.clone() for k, v in opponent.policy.state_dict().items()})
        return OpponentVecEnv(num_envs, opponent, **kwargs)

    monkeypatch.setattr(module, "OpponentVecEnv", recording)
    argv = [
        "--rounds",
        "3",
        "--timesteps",
        "64",
        "--n-envs",
        "2",
        "--seeds",
        "0",
        "--eval-episodes",
        "1",
        "--heldout-seed",
        "50",
        "--out",
        str(tmp_path),
    ]
    summary = self_play(argv)
    records = [json.loads((tmp_path / "seed0" / f"round{k}_{a}" / "round.json").read_text()) for k, a in ((1, "ev"), (2, "tv"), (3, "ev"))]
    assert [r["opponent"] for r in records] == ["mpc", "round1_ev", "round2_tv"]
    # Rounds 2 and 3 met the other side's policy as the round before saved it.
    assert len(met) == 2
    for opponent, folder in zip(met, ("round1_ev", "round2_tv")):
        saved = PPO.load(tmp_path / "seed0" / folder / "model.zip", device="cpu").policy.state_dict()
        assert all((opponent[k] == v).all() for k, v in saved.items())
    # Each side keeps training its own model: the EV's third round continues its first.
    assert records[2]["trained_timesteps"] == 2 * records[0]["trained_timesteps"]
    first, second = (r["evaluations"]["evaluation"] for r in records[:2])
    assert set(first["summaries"]) == {"ppo_ev_vs_tv_mpc"}
    assert set(second["summaries"]) == {"ppo_ev_vs_ppo_tv", "ppo_ev_vs_tv_mpc", "gru_mpc_vs_ppo_tv"}
    assert second["summaries"]["ppo_ev_vs_ppo_tv"]["episodes"] == 2 and first["pair_mean_return"] == {"ev": None, "tv": None}
    assert all(np.isfinite(list(r["evaluations"][e]["pair_mean_return"].values())).all() for r in records[1:] for e in ("evaluation", "heldout"))
    # The held-out evaluation plays other scenarios (seed 50 and the paper scenario, not seed 0 and it).
    heldout = json.loads((tmp_path / "seed0" / "round2_tv" / "heldout" / "episodes.json").read_text())
    evaluated = json.loads((tmp_path / "seed0" / "round2_tv" / "evaluation" / "episodes.json").read_text())
    assert heldout[0][1][0] == evaluated[0][1][0] and heldout[0][1][1] != evaluated[0][1][1]
    assert [s["trained"] for s in summary["evaluation"]] == ["ev", "tv", "ev"] and summary["heldout"][0]["eval_seeds"] == [50, 50]
    text = (tmp_path / "results.md").read_text()
    assert "Seeds 0..0 and the paper scenario" in text and "Seeds 50..50" in text and text.count("| 3 | EV |") == 2
    # A second sweep trains nothing: the models stay as they were.
    models = sorted((tmp_path / "seed0").glob("round*/model.zip"))
    stamps = [m.stat().st_mtime_ns for m in models]
    assert self_play(argv) == summary and [m.stat().st_mtime_ns for m in models] == stamps
    # A sweep of other settings does not take these rounds for its own, nor adds its own beside them.
    for other in (["--eval-seed", "5"], ["--first", "tv"]):
        with pytest.raises(SystemExit, match="a sweep of other settings"):
            self_play([*argv, *other])
    assert not (tmp_path / "seed0" / "round1_tv").exists()
    # A sweep killed after round 2 resumes as if it had not been: round 3 (the EV's round 1 model loaded
    # and trained on) ends with the same evaluations.
    import shutil

    shutil.rmtree(tmp_path / "seed0" / "round3_ev")
    assert self_play(argv) == summary
    resumed = json.loads((tmp_path / "seed0" / "round3_ev" / "round.json").read_text())
    assert without_solve_times(resumed["evaluations"]) == without_solve_times(records[2]["evaluations"])
    assert resumed["trained_timesteps"] == records[2]["trained_timesteps"]


def without_solve_times(value):
    """``value`` without its wall-clock entries (the MPC solve times), recursively."""
    if isinstance(value, dict):
        return {k: without_solve_times(v) for k, v in value.items() if not k.endswith("solve_time_us")}
    return value


def test_both_sb3_forms_refuse_a_seed_that_is_no_integer_naming_it():
    for vec in (make_vec_env(2), OpponentVecEnv(2, SteerFromObservation(), agent="tv")):
        for bad in ("a", 1.5, True):
            with pytest.raises((TypeError, ValueError), match="`seed`"):
                vec.seed(bad)
        assert list(vec.seed(np.int64(3))) == [3, 4], "a NumPy integer is one"
