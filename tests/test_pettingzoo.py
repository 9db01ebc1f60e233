"""The PettingZoo environment: the conformance suites, and the same episode as ah.run."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

import auvhunt as ah  # noqa: E402
from auvhunt.agents.brain import Brain  # noqa: E402
from auvhunt.pettingzoo import HuntEnv, parallel_env  # noqa: E402
from auvhunt.scenarios.seeding import ROLE_AGENT, stream  # noqa: E402
from tests.conftest import ROOT, STATIC  # noqa: E402

FAULTS = ROOT / "scenarios" / "deploy_faults.toml"


def brains_drive(env: HuntEnv, seed: int) -> dict[str, float]:
    """Run one episode with a HAP-IAPF Brain per AUV as the policy; the
    summed rewards."""
    _, infos = env.reset(seed=seed)
    assert env.episode is not None
    brains = {a: Brain(i, env.episode, stream(seed, ROLE_AGENT, i))
              for i, a in enumerate(env.possible_agents)}
    total = dict.fromkeys(env.possible_agents, 0.0)
    while env.agents:
        actions = {a: brains[a].step(infos[a]["observation"], infos[a]["inbox"])[0].accel_mps2
                   for a in env.agents}
        _, rewards, _, _, infos = env.step(actions)
        for a, r in rewards.items():
            total[a] += r
    return total


def test_the_parallel_api_suite_passes() -> None:
    from pettingzoo.test import parallel_api_test

    parallel_api_test(parallel_env(STATIC), num_cycles=150)
    parallel_api_test(parallel_env(FAULTS), num_cycles=150)  # an agent lost at tick 30


def test_the_seed_suite_passes() -> None:
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: parallel_env(STATIC), num_cycles=150)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_brains_through_the_env_write_the_record_of_ah_run(seed: int) -> None:
    sc = ah.load(STATIC)
    env = parallel_env(sc)
    brains_drive(env, seed)
    assert env.record is not None
    ref = ah.run(sc, seed=seed)
    assert env.record.header == ref.record.header
    assert env.record.ticks_bytes() == ref.record.ticks_bytes()
    assert env.completion_step is not None


def test_a_scripted_kill_terminates_the_agent_and_the_records_agree() -> None:
    sc = ah.load(FAULTS)
    env = parallel_env(sc)
    env.reset(seed=0)
    seen: list[list[str]] = []
    while env.agents:
        before = list(env.agents)
        _, _, terminations, _, _ = env.step({a: np.zeros(2) for a in env.agents})
        if "auv_3" in before and "auv_3" not in env.agents:
            assert terminations["auv_3"]
            seen.append(before)
        assert "auv_3" not in env.agents or len(env.record.ticks) < 31  # type: ignore[union-attr]
    assert len(seen) == 1
    brains_drive(env, 0)
    assert env.record.ticks_bytes() == ah.run(sc, seed=0).record.ticks_bytes()  # type: ignore[union-attr]


def test_ends_terminate_on_completion_and_truncate_at_run_steps() -> None:
    env = parallel_env(STATIC)
    total = brains_drive(env, 0)  # HAP-IAPF completes: terminated, with the bonus
    assert env.completion_step is not None and min(total.values()) > -1e9
    env.reset(seed=0)
    while env.agents:
        _, _, terminations, truncations, _ = env.step({a: np.zeros(2) for a in env.agents})
    assert env.completion_step is None  # drifting from the start never completes
    assert not any(terminations.values()) and all(truncations.values())
    assert len(env.record.ticks) == ah.load(STATIC).run.steps + 1  # type: ignore[union-attr]


def test_the_observation_is_the_documented_layout_of_what_the_auv_knows() -> None:
    env = parallel_env(STATIC, obstacle_slots=2)
    n = env.scenario.fleet.count
    lay = env.layout
    assert lay.size == 14 + 5 * 2 + 3 * (n - 1)
    obs, infos = env.reset(seed=1)
    for _ in range(5):
        obs, _, _, _, infos = env.step({a: np.zeros(2) for a in env.agents})
    for a in env.agents:
        v, o = obs[a], infos[a]["observation"]
        assert env.observation_space(a).contains(v)
        assert v[lay.own].tolist() == [*o.pos_m.tolist(), *o.vel_mps.tolist()]
        assert v[4] == float(o.target is not None)
        heard = {p.sender for p in infos[a]["inbox"]}
        masks = v[lay.neighbours][::3]
        assert heard <= {j for j in range(n) if j != o.agent
                         and masks[j - (j > o.agent)] == 1.0}
    # With every packet lost, no AUV believes in any neighbour.
    mute = parallel_env(ah.load(STATIC, {"channel.loss_probability": 1.0}))
    obs, _ = mute.reset(seed=1)
    for _ in range(5):
        obs, *_ = mute.step({a: np.zeros(2) for a in mute.agents})
    assert all(not v[lay.neighbours].any() for v in obs.values())


def test_the_reward_is_the_ring_error_and_actions_act_as_commands() -> None:
    env = parallel_env(STATIC)
    env.reset(seed=0)
    a_max = env.scenario.fleet.max_accel_mps2
    assert env.action_space("auv_0").high.tolist() == [a_max, a_max]
    actions = {a: np.array([a_max, a_max]) for a in env.agents}  # beyond a_max: clipped
    _, rewards, _, _, _ = env.step(actions)
    env.step(actions)  # the entry of tick 1, the state the rewards judge
    rec = env.record
    assert rec is not None and rec.ticks[0].accel == [a_max] * (2 * len(actions))
    pos, target = np.array(rec.ticks[1].pos).reshape(-1, 2), np.array(rec.ticks[1].target)
    error = np.abs(np.linalg.norm(pos - target, axis=1) - env.scenario.task.hunt_radius_m)
    assert [rewards[a] for a in env.possible_agents] == pytest.approx(-0.1 * error)
    speed = np.linalg.norm(np.array(rec.ticks[1].vel).reshape(-1, 2), axis=1)
    assert np.all(speed <= env.scenario.fleet.max_speed_mps + 1e-12)


def test_reset_reseeds_as_run_seed_and_bad_input_is_refused() -> None:
    env = parallel_env(STATIC)
    first, _ = env.reset(seed=4)
    again, _ = env.reset(seed=4)
    assert all(np.array_equal(first[a], again[a]) for a in first)
    env.reset()  # the next seed
    assert env.episode is not None and env.episode.run.seed == 5
    with pytest.raises(ValueError, match="not live agents"):
        env.step({"auv_99": np.zeros(2)})
    with pytest.raises(ValueError, match="two finite numbers"):
        env.step({"auv_0": [np.nan, 0.0]})
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env(STATIC, render_mode="human")
    env.close()
    with pytest.raises(RuntimeError, match="reset"):
        env.step({})


def test_a_refused_step_changes_nothing_and_the_record_is_still_ah_runs() -> None:
    """A NaN action for one AUV refuses the whole step before any AUV
    reports: the episode driven on with good actions is ah.run's."""
    from auvhunt.pettingzoo import Rewards

    sc = ah.load(STATIC)
    env = parallel_env(sc)
    _, infos = env.reset(seed=0)
    assert env.episode is not None
    brains = {a: Brain(i, env.episode, stream(0, ROLE_AGENT, i))
              for i, a in enumerate(env.possible_agents)}
    tick = 0
    while env.agents:
        actions = {a: brains[a].step(infos[a]["observation"], infos[a]["inbox"])[0].accel_mps2
                   for a in env.agents}
        if tick == 11:  # every bad kind of action, each refused whole
            for bad in ([np.nan, 0.0], "ab", [1.0, 2.0, 3.0], None):
                with pytest.raises(ValueError, match="action of auv_5: expected two finite"):
                    env.step({**actions, "auv_5": bad})
            with pytest.raises(ValueError, match="actions for 0: not live agents"):
                env.step({**actions, 0: [0.0, 0.0]})  # type: ignore[dict-item]
        _, _, _, _, infos = env.step(actions)
        tick += 1
    assert env.record is not None
    assert env.record.ticks_bytes() == ah.run(sc, seed=0).record.ticks_bytes()
    with pytest.raises(ValueError, match=r"rewards: expected a Rewards"):
        parallel_env(STATIC, rewards={"completion": 5})  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"Rewards.ring_per_m: expected a finite number"):
        Rewards(ring_per_m=float("nan"))
