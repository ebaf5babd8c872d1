"""The Gymnasium environment ``LaneChangeMPC-v0``."""

from __future__ import annotations

import sys
import warnings
from typing import Any

import gymnasium as gym
import numpy as np

from lanechange_mpc import _core
from lanechange_mpc._config import default_driver, hud_lines, observation_spec, reset_request, seed_value
from lanechange_mpc._form import RustForm


class LaneChangeEnv(RustForm, gym.Env):
    """Two vehicles on a straight 3-lane highway (Dang et al. 2023); the agent drives one of them.

    ## Description
    The ego vehicle (EV) and a target vehicle (TV) follow the kinematic bicycle model (RK4 at 0.05 s,
    inputs held for the 0.2 s control period). By default the agent drives the EV while the TV, driven by
    the paper's MPC, changes into the EV's lane (randomised scenarios) - the situation the paper's
    GRU-informed MPC is built for. With ``agent="tv"`` the agent drives the TV against the GRU-MPC EV.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``, mapped linearly onto the controlled vehicle's input bounds:

    | Num | Action | Min | Max | Unit |
    |-----|--------|-----|-----|------|
    | 0 | acceleration `a` | -9 | 6 | m/s^2 |
    | 1 | steering angle `delta` | -0.52 | 0.52 | rad |

    Values outside ``[-1, 1]`` are clipped; NaN/inf or a wrong shape raise ``InvalidActionError``
    (a ``ValueError``). With ``action="meta"``: ``Discrete(5)``, ``self.action_names`` = keep (0), lane_left,
    lane_right, faster, slower (+-2 m/s), executed by the vehicle's own GRU-MPC with its safety constraint.

    ## Observation Space
    ``Box(float32)``, ego-centric (ego = the agent's vehicle, other = the other vehicle), clipped to bounds
    that follow the road width ``W`` (15.75 m by default) and the MPCs' largest speed bound ``v_max``
    (70 m/s by default; the default bounds in brackets):

    | Num | Observation | Min | Max | Unit |
    |-----|-------------|-----|-----|------|
    | 0 | ego lateral position `y` | -W (-15.75) | 2W (31.5) | m |
    | 1 | ego heading `psi` | -pi | pi | rad |
    | 2 | ego speed `v` | 0 | v_max + 10 (80) | m/s |
    | 3 | ego reference lane centre | 0 | W (15.75) | m |
    | 4 | other `x - x_ego` | -200 | 200 | m |
    | 5 | other `y - y_ego` | -2W (-31.5) | 2W (31.5) | m |
    | 6 | other heading | -pi | pi | rad |
    | 7 | other speed | 0 | v_max + 10 (80) | m/s |

    ``observation="history"`` appends the other vehicle's last 30 positions (0.1 s apart, oldest first) as
    ``(dx, dy)`` pairs relative to the ego vehicle (60 values, bounded as 4 and 5);
    ``"prediction"`` appends the shipped GRU's prediction of the other vehicle 1..10 control periods
    ahead (0.2 .. 2.0 s by default; 10 points whatever the MPC horizon) the same way (20 values); ``"history+prediction"`` appends both.

    ## Rewards
    ``-reward_scale * stage_cost - collision_penalty * collision - off_road_penalty * off_road`` with the
    MPC stage cost ``||xi - xi_ref||_Q^2 + ||u||_R^2`` of the agent's vehicle (paper's ``Q``, ``R``;
    reference: its task's lane centre, heading 0, its reference speed).

    ## Starting State
    ``reset(seed=...)`` draws a scenario: EV in a random lane at 17-23 m/s, TV 8-25 m ahead in an adjacent
    lane at 15-22 m/s, planning to change into the EV's lane (probability 0.8) after 0-2 s; a cut-in that
    would leave the EV less than a 2 m gap when braking at 4 m/s^2 starts at the nearest acceptable time
    of those 0-2 s, or not at all (a MOBIL-style safety criterion;
    ``sim_config={"scenario": {"gap_acceptance": None}}`` turns it off). Same seed, same episode.
    ``options={"scenario": "paper"}`` gives the paper's scenario: EV ``(28, 7.875, 0, 20)``, TV
    ``(36, 2.625, 0, 18)`` changing into the middle lane at once; ``options={"scenario_seed": s}`` gives
    the scenario that ``lanechange evaluate`` and :mod:`lanechange_mpc.evaluate` use for seed ``s`` (not
    with ``"paper"``). A reset with other options or values is refused before it changes anything: the
    episode under way and the random stream stay as they were.

    ## Episode End
    Termination: the vehicles' rectangles overlap (collision) or a vehicle leaves the road. Truncation:
    after ``max_episode_steps`` steps (default 50 = 10 s; the constructor's keyword), decided by the Rust
    core, so a restored state (``set_state``, pickle, deepcopy) truncates at the right step;
    ``gymnasium.make`` adds no ``TimeLimit``. Gymnasium reserves ``gymnasium.make(...,
    max_episode_steps=k)`` for its own ``TimeLimit(k)``, which then also truncates (at ``min(k, 50)``; a
    longer one warns at the first reset) but is not part of the state: ``env.unwrapped.set_state`` does
    not restore its count. A registered id whose ``kwargs`` hold ``max_episode_steps`` gives it to the
    environment.

    ## Arguments
    ``gymnasium.make("LaneChangeMPC-v0", agent="ev", ev_driver="gru_mpc", tv_driver="mpc",
    observation="kinematics", action="continuous", reward_scale=0.01, collision_penalty=100.0, off_road_penalty=100.0,
    max_episode_steps=50, info="full", sim_config=None, render_mode=None, render_width=640, render_height=200, render_hud=False,
    timing_info=False)``; ``render_width``, ``render_height``, ``render_hud`` (frames with a head-up display) and
    ``timing_info`` are the forms' own keywords (``lanechange_mpc._config.FormOptions``), the others after ``agent``
    those of :class:`lanechange_mpc.EnvOptions`; every form (vector, SB3, PettingZoo) takes them all.
    ``info`` (``info="full"``, the default) holds ``time_s``, ``step``, ``distance_m``, ``ellipse_value``, ``collision``, ``ev_off_road``,
    ``tv_off_road``, both states and inputs (``ev_state``, ``tv_state``, ``ev_input``, ``tv_input``), ``stage_costs`` and the MPC drivers' ``status``/``backend``/``clarabel_stand_ins``/
    ``iterations``/``max_safety_slack``
    (``ev_mpc``/``tv_mpc``); ``timing_info=True`` adds their wall-clock ``solve_time_us`` (off by default so
    that the same seed and actions give identical infos); ``info="minimal"`` keeps only ``collision``,
    ``ev_off_road`` and ``tv_off_road`` (a cheaper step for training loops). The reset ``info`` has ``ev_state``, ``tv_state``,
    ``time_s``, ``step``, ``ev_driver`` and ``tv_driver``. The native vector form (``gymnasium.make_vec``) carries
    the same keys as arrays with Gymnasium's ``_key`` masks, the SB3 ``VecEnv`` as SB3's list of dicts;
    both take ``render_mode="rgb_array"`` and the same seeds
    (sub-environment ``i`` of ``reset(seed=s)`` plays the first episode of ``reset(seed=s + i)`` here).
    Drivers: ``mpc``, ``gru_mpc``, ``cv_mpc``, ``oracle_mpc``, ``reactive_mpc`` (looks at the other
    vehicle: re-decides its lane change every step, MOBIL-style; its ``info[...]["lane_change"]`` is
    ``not_due``, ``waiting``, ``changing``, ``aborted`` or ``completed``), ``game_mpc`` (iterated best response of
    both vehicles' MPCs; its ``info["ev_mpc"/"tv_mpc"]["game"]`` holds ``rounds``, ``converged``,
    ``residual_m``), ``scripted``, ``constant_speed``, or a :class:`lanechange_mpc.MpcDriver` (the MPC on
    your own predictor) for the vehicle the agent does not drive; a driver keyword for the agent's own
    vehicle is an error.
    ``sim_config`` overrides any ``SimConfig`` field (e.g. ``{"ev_mpc": {"horizon": 12}}``); bad values
    raise ``ValueError`` naming the field.

    ## Version History
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array", "human", "ansi"], "render_fps": 5}
    _EPISODE_ATTRIBUTES = {
        "_np_random": (np.random.Generator, type(None)),
        "_np_random_seed": (int, type(None)),
        "_needs_reset": (bool,),
        "_last_reward": (float, type(None)),
    }
    _FORM = "single environment"
    #: Whether the first reset looked for a longer ``TimeLimit`` around the environment (a class default,
    #: so that an environment pickled without the attribute reads).
    _outer_time_limit_checked = False

    def __init__(self, agent: str = "ev", *, render_mode: str | None = None, **options: Any) -> None:
        setup = self._build([agent], options, render_mode)
        self.agent = agent
        #: Control periods after which the core truncates an episode.
        self.max_episode_steps = setup.options.max_episode_steps
        self._last_reward: float | None = None
        self.observation_space, self.observation_names = observation_spec(self._core)
        self.action_space = setup.action_space
        self._needs_reset = True
        self._figure = None

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        request = reset_request(options)
        if not self._outer_time_limit_checked:
            self._outer_time_limit_checked = True
            self._warn_about_an_outer_time_limit()
        super().reset(seed=seed_value(seed))
        try:
            (obs,) = self._open_core().reset(request.episode_seed(self.np_random), request.scenario)
        except _core.DriverError:
            self._needs_reset = True  # a driver failed to start the episode: none is under way
            raise
        self._needs_reset = False
        self._last_reward = None
        # The step infos' keys for the same quantities: `ev_state`, `tv_state`, `time_s` (+ the drivers).
        info = self._open_core().vehicle_states()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _warn_about_an_outer_time_limit(self) -> None:
        """Warns when a longer ``TimeLimit`` wraps this environment: ``gymnasium.make(...,
        max_episode_steps=k)`` gives ``k`` to the ``TimeLimit`` it adds and not to the environment, which
        truncates its own episodes, so longer episodes would silently end at the environment's limit (a
        shorter ``TimeLimit`` does truncate, as documented). Only the wrapper knows it wraps: it is found
        among the frames of this first ``reset``'s callers, and the warning points at the first caller
        outside Gymnasium and this package (the user's ``reset``)."""
        frame, depth = sys._getframe(1).f_back, 3  # reset's caller, and its `stacklevel`
        limit = None
        while frame is not None:
            outer = frame.f_locals.get("self")
            if limit is None and isinstance(outer, gym.wrappers.TimeLimit) and outer.unwrapped is self:
                limit = outer._max_episode_steps
            elif limit is not None and not frame.f_globals.get("__name__", "").startswith(("gymnasium", "lanechange_mpc")):
                break
            frame, depth = frame.f_back, depth + 1
        if limit is not None and limit > self.max_episode_steps:
            warnings.warn(
                f"a TimeLimit({limit}) wraps this environment (as gymnasium.make(..., max_episode_steps={limit}) adds), which "
                f"truncates its own episodes at max_episode_steps={self.max_episode_steps}: episodes end at step "
                f"{self.max_episode_steps}. For {limit}-step episodes give the limit to the environment: "
                f"lanechange_mpc.env.LaneChangeEnv(max_episode_steps={limit}), or gymnasium.register an id with "
                f"kwargs={{'max_episode_steps': {limit}}} (entry_point='lanechange_mpc.env:LaneChangeEnv') and make it "
                "without max_episode_steps",
                stacklevel=depth,
            )

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        if self._needs_reset:
            raise _core.EpisodeStateError("call reset() before step() (no episode has started, the last one has ended, or its reset failed)")
        obs, reward, terminated, truncated, info = self._step_one(action)
        # The core returns Python floats and bools (what SB3's checker asks for).
        self._needs_reset = terminated or truncated
        self._last_reward = reward
        if self.render_mode == "human":
            self.render()
        return obs, reward, terminated, truncated, info

    def episode_metrics(self) -> dict[str, Any]:
        """Evaluation metrics of the current episode, computed as by the baseline evaluation."""
        import json

        return json.loads(self._open_core().episode_metrics())

    def baseline_action(self, driver: str | None = None) -> np.ndarray:
        """The normalised action ``driver`` (a built-in name or a registered :class:`lanechange_mpc.MpcDriver`'s
        name; default the one the agent's vehicle has without an agent, as for
        :class:`lanechange_mpc.policies.MpcPolicy`) would take for the agent's vehicle now, in float64: stepping with it drives exactly as the
        driver does in an evaluation (the action space's float32 would round it; the step maps the action
        back to the very input), for a predictor that starts every episode over (it keeps no state, or forgets
        it in ``reset()``). Each driver is one object kept through the episode, as in an evaluation; asked
        again before the next step it gives the same answer without solving again. Its MPC warm-starts from
        the steps at which it was asked, so a driver asked only at some steps may answer later ones
        differently in the last digits (and by more with ``linearization="previous_plan"``, which linearises
        along its previous plan). A meta-action environment has none
        (:class:`lanechange_mpc.policies.MpcPolicy` gives its meta-action baseline)."""
        self._check_continuous_actions()
        driver = default_driver(self.agent) if driver is None else driver
        return np.asarray(self._open_core().baseline_action(self.agent, driver), dtype=np.float64)

    def add_driver(self, driver: Any) -> str:
        """Registers an :class:`lanechange_mpc.MpcDriver` for :meth:`baseline_action`; returns its name."""
        self._register_driver(driver)
        return driver.name

    def render(self) -> np.ndarray | str | None:
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array', 'human' or 'ansi'")
            return None
        if self.render_mode == "ansi":
            s = self._open_core().vehicle_states()
            ev, tv = s["ev_state"], s["tv_state"]
            return (
                f"t={s['time_s']:5.1f} s  EV x={ev[0]:7.2f} y={ev[1]:6.3f} psi={ev[2]:+.3f} v={ev[3]:5.2f}  "
                f"TV x={tv[0]:7.2f} y={tv[1]:6.3f} psi={tv[2]:+.3f} v={tv[3]:5.2f}\n"
            )
        hud = hud_lines(self._open_core().vehicle_states(), [self.agent], [self._last_reward]) if self.render_hud else []
        frame = self._open_core().render_rgb(*self.render_size, hud)
        if self.render_mode == "rgb_array":
            return frame
        return self._show(frame)

    def _show(self, frame: np.ndarray) -> None:
        try:
            import matplotlib.pyplot as plt
        except ImportError as e:  # pragma: no cover - depends on the installation
            raise gym.error.DependencyNotInstalled('render_mode="human" needs matplotlib: pip install "lanechange-mpc[render]"') from e
        if self._figure is None:
            plt.ion()
            self._figure = plt.figure("LaneChangeMPC-v0")
            self._image = self._figure.gca().imshow(frame)
            self._figure.gca().set_axis_off()
        else:
            self._image.set_data(frame)
        if plt.get_backend().lower() == "agg":
            # No display (tests, CI): draw without the interactive event loop, which would only warn.
            self._figure.canvas.draw()
        else:
            self._figure.canvas.draw_idle()
            plt.pause(1.0 / self.metadata["render_fps"])
        return None

    def close(self) -> None:
        """Closes the display window and frees the Rust core: afterwards ``reset`` and ``step`` raise
        ``EpisodeStateError`` (closing again is allowed)."""
        if self._figure is not None:
            import matplotlib.pyplot as plt

            plt.close(self._figure)
            self._figure = None
        self._core = None
