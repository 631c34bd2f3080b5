"""Finite-time target reaching with a torque-controlled Barrett WAM (the paper's task, section IV)."""

from __future__ import annotations

import types

import mujoco
import numpy as np
from gymnasium import Env, spaces, utils
from gymnasium.envs.mujoco.mujoco_env import MujocoEnv

from .. import mjlog
from ..config import check_bool
from ..cost import CostWeights, ReachCost
from ..model import ASSETS, arm_spec, configure_model, gravity_compensation, load_model
from ..tasks import Target, resolve_target
from . import checks, conventions, episode, stepping
from .perturbation import Perturbations

DEFAULT_CAMERA_CONFIG = {"distance": 2.1, "azimuth": 145.0, "elevation": -18.0, "lookat": np.array([0.2, 0.0, 0.15])}

#: Order of the reward terms in ``info`` (each ``reward_<name>``); the reward is their sum.
REWARD_TERMS = (
    "energy",
    "joint_limit",
    "velocity_limit",
    "soft_start_stop",
    "position",
    "velocity",
    "orientation",
)


class WamReachEnv(MujocoEnv, utils.EzPickle):
    """Reach a target in a fixed time with a torque-controlled Barrett WAM, minimising the paper's cost.

    ## Description
    Mitrovic et al. (ICRA 2010), section IV: starting at rest at q0 = (0, -0.89, 0, 2.0) rad, move the end
    effector to a target in 1.6 s (K = 800 steps of 2 ms) using as little energy as possible and stop
    there. The plant is our MJCF model of the WAM (``envs/assets``) with the friction of the paper's
    Table I as true Coulomb (``frictionloss``) plus viscous (``damping``) friction, and reflected rotor
    inertia (``armature``). Registered ids: ``WamReach4-v0`` (4-DoF, targets center/left/right),
    ``WamReach7-v0`` (7-DoF, same targets, position only), ``WamReach7Pose-v0`` (7-DoF, pose targets
    front/down of section IV-B.2).

    ## Action Space
    ``Box(low=-tau_max, high=tau_max, shape=(nu,), float64)``: joint torques, N m, one per joint (motor
    ``motorI`` on ``jointI``, gear 1). Bounds are the actuators' ``ctrlrange``: the continuous joint torque
    limits derived in ``envs/assets/README.md`` (62.58, 84.18, 50.11, 26.82, 6.75, 6.75, 1.36 N m), in
    float64 so that they are bit for bit the clip the env applies (float32 cannot hold 26.82).
    Out-of-range torques are clipped to the bounds; the clipped torque is what the cost and the energy
    metrics see, and what the plant gets before the disturbances of ``perturbations`` (torque and control
    noise). An action of the wrong shape, or with NaN/inf, raises ``ValueError``; one that is not real numbers
    (strings, complex) ``TypeError``. The action is held for ``frame_skip`` plant steps of 2 ms.

    ## Observation Space
    ``Box(-inf, inf, float64)``; ``observation_structure`` gives the sizes and ``obs_slices`` the slices:

    | entries | meaning | unit |
    |---|---|---|
    | ``qpos`` (nq) | joint angles ``joint1..`` | rad |
    | ``qvel`` (nv) | joint speeds | rad/s |
    | ``target_pos`` (3) | target position in frame 0 (shoulder) | m |
    | ``target_rot`` (9, pose task only) | target rotation matrix, row-major | 1 |
    | ``phase`` (1) | k / K, the elapsed fraction of the horizon (k in 2 ms steps) | 1 |

    ## Rewards
    ``reward = -(cost of the 2 ms steps covered by this env step)``, plus ``-(terminal cost)`` on the last
    step, with the cost of :class:`~wam_ofc_gym.cost.ReachCost` (eqs. 3, 12-15). The sum of an episode's
    rewards is exactly minus the paper's total cost v*, for any ``frame_skip``. ``info`` carries the terms
    ``reward_energy, reward_joint_limit, reward_velocity_limit, reward_soft_start_stop, reward_position,
    reward_velocity, reward_orientation`` (summing exactly to the reward), ``ee_pos`` (m), ``target_pos``
    (m), ``distance`` (m), ``torque`` (the commanded, clipped torque u, N m; the disturbances of
    ``perturbations``, e.g. the control noise ``sigma u * eps``, act on top of it), ``step_index`` (k),
    and ``contact_force`` (peak force on the obstacle in this step, N). On the last step it adds ``target_error`` (m), ``energy_abs``
    (sum over 2 ms steps and joints of |u|, the paper's Fig. 6 "energy", N m), ``energy_sq``
    (sum u^2 dt, N^2 m^2 s), ``total_cost`` and, for the pose task, ``orientation_error_ypr`` (rad).
    ``info["diverged"]`` is False on every step of a sane episode (see Episode End).

    ## Starting State
    At rest at q0 (or ``options["q0"]``; ``init_qpos`` = q0, ``init_qvel`` = 0), plus the initial-state noise of
    ``perturbations`` or ``reset_noise_scale``; the arm is meant to be held by gravity compensation g(q0)
    (``info["u_init"]``, also :meth:`gravity_compensation`). ``reset_noise_scale`` s (Gymnasium v5's name)
    scales the reproduction's trial variation of the start state (:func:`wam_ofc_gym.rollout.trial_perturbations`):
    Gaussian noise of std s * 0.005 rad on every joint angle and s * 0.01 rad/s on every joint speed, drawn
    from the env's seeded generator. The default s = 0 keeps the paper's exact start (Gymnasium's v5 envs
    default to a small noise instead; here the noiseless start is the documented task, and the trial
    variation is the reproduction's, s = 1). ``reset_noise_scale`` together with ``perturbations`` that set
    ``qpos_noise_std`` / ``qvel_noise_std`` is an error; a reset option ``perturbations`` replaces both for
    that episode.

    ## Episode End
    ``terminated=True`` when the horizon K (in 2 ms steps) is reached: the task has a fixed duration and
    the phase is in the observation. ``truncated`` is always False: the env ends its own episodes, for every
    ``horizon`` and ``frame_skip``, so the ids are registered without a ``TimeLimit`` (and without
    Gymnasium's passive checker, whose first-reset bookkeeping breaks every later step when that first
    reset raises; the env passes ``gymnasium.utils.env_checker.check_env``).

    Divergence: a step whose simulation diverged (MuJoCo's instability warnings, or an absurd joint state:
    :mod:`~wam_ofc_gym.envs.checks`) also ends the episode, with ``terminated=True``,
    ``info["diverged"] = True``, ``info["diverged_reason"]`` and a :class:`~wam_ofc_gym.envs.checks.DivergenceWarning`;
    its reward holds the stage costs only (no terminal cost of a meaningless state), its info the end-of-episode
    metrics, and :func:`wam_ofc_gym.metrics.summarize` reports ``diverged = 1``. Further steps raise until
    ``reset``. MuJoCo's own messages never reach stdout or ``MUJOCO_LOG.TXT``: the first env installs the
    process-wide handler of :mod:`wam_ofc_gym.mjlog`, which turns them into Python warnings.

    ## Errors, copies
    ``reset`` checks its options, target, start posture and perturbations before it changes anything: after a
    ``reset`` that raised, the env (including its random generator) is exactly as before. A raw env steps from
    q0 at rest before its first ``reset``. ``copy.deepcopy`` and ``pickle`` keep the episode: the copy steps
    bit for bit like the original.

    ## Arguments
    The task:

    | kwarg | default | meaning |
    |---|---|---|
    | ``dof`` | 4 | 4 or 7 joints |
    | ``orientation`` | False | pose task (target orientation in the cost and the observation) |
    | ``target`` | "center" ("front" for pose) | name, "random", (3,) position, 4x4 matrix or {"pos", "rot"} |
    | ``frame_skip`` | 1 | plant steps (2 ms) per env step; must divide ``horizon`` |
    | ``horizon`` | 800 | K, task length in 2 ms steps (1.6 s) |
    | ``cost_weights`` | paper's | :class:`~wam_ofc_gym.cost.CostWeights` or dict of overrides |
    | ``velocity_limits`` | no-load speeds | (nv,) rad/s for eq. 14 |
    | ``perturbations`` | none | :class:`~wam_ofc_gym.envs.perturbation.Perturbations` or dict |
    | ``armature`` | True | reflected rotor inertia on |
    | ``friction`` | True | plant friction (Table I) on |
    | ``q0`` | paper's | (nq,) start posture, rad |
    | ``reset_noise_scale`` | 0.0 | initial-state noise, times the trial variation (Starting State) |
    | ``xml_file`` | None | path of a user MJCF replacing the built-in scene (below) |
    | ``body_quantities`` | False | ``mj_rnePostConstraint`` after each step (below) |

    Rendering, as Gymnasium's MuJoCo v5 envs (``MujocoEnv`` and its ``MujocoRenderer``):

    | kwarg | default | meaning |
    |---|---|---|
    | ``render_mode`` | None | "human", "rgb_array", "depth_array" or "rgbd_tuple" (an (rgb, depth) tuple) |
    | ``width``, ``height`` | 480, 480 | frame size, pixels, 1..16384 (the offscreen buffer grows to it) |
    | ``camera_id`` | None | -1 (free camera) or a camera index of the model (0: ``side``) |
    | ``camera_name`` | None | a camera of the model ("side"); not together with ``camera_id`` |
    | ``default_camera_config`` | azimuth 145, elevation -18, distance 2.1 m, lookat (0.2, 0, 0.15) m | ``mujoco.MjvCamera`` attributes set on the free camera |
    | ``max_geom`` | 1000 | geoms the render scene holds, 1..1e6 |
    | ``visual_options`` | None | ``{mujoco.mjtVisFlag: bool}`` render flags |

    Unknown cameras, camera keys or flags are a ``ValueError`` naming the kwarg and the allowed values. Headless
    rendering needs ``MUJOCO_GL=egl`` or ``osmesa``: without a backend the first ``render()`` raises a
    ``RuntimeError`` saying so; ``render_mode="human"`` on Linux without ``DISPLAY`` / ``WAYLAND_DISPLAY`` is a
    ``RuntimeError`` at construction (GLFW would abort the interpreter). ``gymnasium.wrappers.RecordVideo``
    (``rgb_array``) needs ``moviepy``: the ``[video]`` extra.

    ``xml_file``: an MJCF (path relative to the working directory, ``~`` expanded) that replaces the built-in
    ``envs/assets/scene{4,7}.xml`` as the plant, e.g. with other masses or geometry. It must be the ``dof``-joint
    task's scene: ``dof`` limited hinge joints, one ``<motor>`` per joint with a ``ctrlrange`` (the action
    bounds), bodies ``link1..``, the site ``ee``, the mocap bodies ``target`` and ``obstacle`` (geom
    ``obstacle``) and ``timestep="0.002"``; anything else is a ``ValueError`` naming ``xml_file`` and what is
    missing. ``armature`` / ``friction`` apply to it as to the built-in model. It changes the plant only: the
    ILQG policy's internal model (:mod:`wam_ofc_gym.dynamics`) stays the built-in robot.

    ``body_quantities``: MujocoEnv v5 calls ``mujoco.mj_rnePostConstraint`` after its ``frame_skip`` ``mj_step``
    calls, so that ``data.cacc``, ``data.cfrc_int`` and ``data.cfrc_ext`` (body accelerations, interaction and
    external forces) hold values; MuJoCo computes them only on request. Nothing in this env reads them
    (rewards, observations and info are the same either way), and the pass costs 2-4 us, about a tenth of an
    ``mj_step`` of the arm, 5-15 % of the env's step at ``frame_skip=1`` (``bench/body_quantities_speed.py``, two
    runs at load 4-14 on 2 cores: env steps/s on / off 0.86 and 0.95 for 4-DoF, 0.92 and 0.85 for 7-DoF), so it is
    off by default; ``body_quantities=True`` calls it once at the end of every env step (after the
    ``frame_skip`` plant steps), as MujocoEnv v5 / Reacher-v5 do. (The batched vector env refuses it.)

    ``reset(options=...)`` accepts ``target``, ``q0`` and ``perturbations`` for one episode.

    ## Spec
    ``env.spec.max_episode_steps`` is ``horizon / frame_skip`` (200 for ``gym.make(id, frame_skip=4)``): the
    number of env steps after which the env ends the episode itself (``terminated=True``). The ids are
    registered without a ``TimeLimit``, so ``gym.make(id)`` truncates nothing; ``gym.make(env.spec)`` re-makes
    the env with a ``TimeLimit`` of that same length, which then also sets ``truncated=True`` on the last step
    (Gymnasium's ``TimeLimit``), and ``gym.make(id, max_episode_steps=n)`` truncates at n. ``env.spec.kwargs``
    holds the kwargs as JSON data (arrays as lists, ``Perturbations`` / ``CostWeights`` / ``Target`` as dicts
    or lists), so ``env.spec.to_json()`` works and ``gym.make(EnvSpec.from_json(...))`` makes the same env.

    ## Gymnasium's env tests
    Gymnasium 1.4's ``tests/envs/test_envs.py``, ``tests/envs/mujoco/test_mujoco_v5.py`` and
    ``test_mujoco_rendering.py``, adapted to these ids in ``tests/test_gym_anchor_*.py``, pass except where they
    cannot apply:

    * ``frame_skip`` 3 (their ``test_frame_skip`` runs 1-5): it does not divide the 800-step horizon, and the
      reward is the exact cost of whole 2 ms steps up to the horizon, so it is a ``ValueError`` listing the
      divisors; 1, 2, 4, 5 pass.
    * ``reset_noise_scale``'s default: theirs is > 0, ours 0 (Starting State); with 0 both start at
      ``init_qpos`` / ``init_qvel`` exactly.
    * the passive env checker: not applied by ``gym.make`` (Episode End); with ``disable_env_checker=False``
      reset and step warn nothing, and ``check_env`` passes.
    * ``human`` rendering: needs a display, so headless it is the ``RuntimeError`` above, not a window.
    * the float32 action space of ``MujocoEnv``: float64 here (Action Space).
    * the x/y position and velocity ``info`` keys, survive rewards, the centre-of-mass and pendulum-height checks
      and the ``Ant``/``Humanoid`` model counts: they belong to locomotion tasks (this env's ``info`` keys are
      listed under Rewards; its own model counts and ``info`` are tested instead); the v4/v5 comparisons: there
      is one version; ``add_marker`` and ``OffScreenViewer`` on a bare model test Gymnasium's renderer, not the env.

    ``gym.make_vec(id, num_envs, vectorization_mode="vector_entry_point")`` gives the batched
    :class:`~wam_ofc_gym.envs.vector.WamReachVectorEnv` (bit for bit ``num_envs`` of this env).

    ## Version History
    * v0 (issue 13, same id: rewards, observations and info are bit for bit unchanged,
      ``tests/test_env_reference.py``): Gymnasium MuJoCo v5 kwargs ``xml_file``, ``reset_noise_scale``,
      ``camera_id``, ``max_geom``, ``visual_options``, render mode ``rgbd_tuple``, ``body_quantities``;
      ``spec.max_episode_steps`` = horizon / frame_skip and JSON-able spec kwargs; MujocoEnv's action-shape
      error wording; clear errors without a display or OpenGL backend.
    * v0 (initial): the paper's task, ``frame_skip``, ``horizon``, perturbations, ``render_mode``, ``width``,
      ``height``, ``camera_name``, ``default_camera_config``.
    """

    metadata = {"render_modes": ["human", "rgb_array", "depth_array", "rgbd_tuple"]}

    def __init__(
        self,
        dof: int = 4,
        orientation: bool = False,
        target=None,
        frame_skip: int = 1,
        horizon: int = 800,
        cost_weights: CostWeights | dict | None = None,
        velocity_limits=None,
        perturbations: Perturbations | dict | None = None,
        armature: bool = True,
        friction: bool = True,
        q0=None,
        render_mode: str | None = None,
        width: int = 480,
        height: int = 480,
        camera_name: str | None = None,
        default_camera_config: dict | None = None,
        xml_file: str | None = None,
        reset_noise_scale: float = 0.0,
        camera_id: int | None = None,
        max_geom: int = 1000,
        visual_options: dict | None = None,
        body_quantities: bool = False,
    ):
        utils.EzPickle.__init__(
            self, dof, orientation, target, frame_skip, horizon, cost_weights, velocity_limits, perturbations,
            armature, friction, q0, render_mode, width, height, camera_name, default_camera_config, xml_file,
            reset_noise_scale, camera_id, max_geom, visual_options, body_quantities,
        )
        k = checks.check_env_kwargs(dof, orientation, frame_skip, horizon, armature, friction, render_mode, width,
                                    height, self.metadata["render_modes"])
        dof, orientation, frame_skip, horizon, width, height = (k[n] for n in ("dof", "orientation", "frame_skip",
                                                                                "horizon", "width", "height"))
        rk = conventions.check_render_kwargs(camera_id, camera_name, default_camera_config, max_geom, visual_options)
        self._xml_file = None if xml_file is None else conventions.xml_path(xml_file)
        self._body_quantities = check_bool(body_quantities, "body_quantities")
        conventions.check_display(render_mode)
        self.arm = arm_spec(dof)
        self._orientation = orientation
        self._armature = k["armature"]
        self._friction = k["friction"]
        self.horizon = horizon
        self._weights = CostWeights.from_any(cost_weights)
        vlim = checks.check_velocity_limits(velocity_limits, self.arm.velocity_limits)
        self._default_perturbations = conventions.check_reset_noise_scale(reset_noise_scale,
                                                                          Perturbations.from_any(perturbations))
        mjlog.install()  # MuJoCo's messages become Python warnings (process-wide, see wam_ofc_gym.mjlog)
        self.metadata = dict(self.metadata, render_fps=int(np.round(1.0 / (0.002 * frame_skip))))

        MujocoEnv.__init__(
            self,
            self._xml_file or str(ASSETS / self.arm.scene_xml),
            frame_skip,
            observation_space=None,
            render_mode=render_mode,
            width=width,
            height=height,
            camera_id=rk["camera_id"],
            camera_name=rk["camera_name"],
            default_camera_config=DEFAULT_CAMERA_CONFIG if rk["default_camera_config"] is None
            else rk["default_camera_config"],
            max_geom=rk["max_geom"],
            visual_options=rk["visual_options"],
        )
        conventions.check_camera(self.model, rk["camera_id"], rk["camera_name"])
        self._find_model_ids(dof)
        m = self.model
        self._q0_default = self._check_q0(self.arm.q0 if q0 is None else q0)
        self.init_qpos, self.init_qvel = self._q0_default.copy(), np.zeros(m.nv)  # MujocoEnv's: the state at rest at q0
        self._target_spec = ("front" if orientation else "center") if target is None else target
        self._vlim = vlim
        first = self._resolve(self._target_spec, np.random.default_rng(0))  # validates the kwarg now
        self._layout_observation(orientation)
        self.target = None
        # a steppable state before the first reset: q0 at rest, the default task and perturbations
        pert = self._default_perturbations
        stds = pert.stds(m.nv)
        checks.check_qvel_noise(stds[2], vlim)
        self._start(episode.Episode(first, pert, stds[0], checks.pulse_bodies(m, pert.force_pulses), self._q0_default,
                             self._q0_default.copy(), np.zeros(m.nv)))
        self._step_constants = stepping.StepConstants(self.cost)  # the same for every task of this env
        self._bind_step()

    # ------------------------------------------------------------------ set-up helpers
    def _find_model_ids(self, dof: int) -> None:
        """The ids of the hand site, the target and obstacle mocap bodies, the obstacle geom and the links, and
        the arm's reach bound ``self.reach`` (m)."""
        m = self.model
        self._site = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "ee")
        self._target_mocap = m.body_mocapid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "target")]
        obs_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "obstacle")
        self._obstacle_mocap = m.body_mocapid[obs_body]
        self._obstacle_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "obstacle")
        self._robot_bodies = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"link{i}") for i in range(1, dof + 1)}
        # reach bound: the sum of the joint-frame offsets along the chain plus the tool offset
        chain = [m.body(f"link{i}").pos for i in range(1, dof + 1)] + [m.site_pos[self._site]]
        self.reach = float(sum(np.linalg.norm(p) for p in chain))

    def _layout_observation(self, orientation: bool) -> None:
        """The observation's layout (``observation_structure``, ``obs_slices``, ``observation_space``) and its
        plausibility bounds; the views of MuJoCo's warning counters and state, the control bounds and the buffers
        of the lean step (envs/stepping.py); the motors' joints and gears (for the control noise)."""
        m = self.model
        self.observation_structure = {
            "qpos": m.nq, "qvel": m.nv, "target_pos": 3, "target_rot": 9 if orientation else 0, "phase": 1,
        }
        self.obs_slices, start = {}, 0
        for name, size in self.observation_structure.items():
            self.obs_slices[name] = slice(start, start + size)
            start += size
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(start,), dtype=np.float64)
        self._obs_buffer = np.zeros(start)
        self._obs_bound = checks.observation_bound(m, self.obs_slices, start)
        self._obs_weights, self._obs_r2 = checks.screen_weights(self._obs_bound)
        self._warning_counts = self.data.warning.number  # a view: MuJoCo's counters, read every step
        self._ctrl_low, self._ctrl_high = self.action_space.low.copy(), self.action_space.high.copy()
        self._mj_messages: list = []
        # the lean step's views and buffers (envs/stepping.py)
        self._qpos, self._qvel = self.data.qpos, self.data.qvel
        self._sl_q, self._sl_qd = self.obs_slices["qpos"], self.obs_slices["qvel"]
        self._x_buf, self._e_buf = np.zeros(m.nq + m.nv), np.zeros(m.nq + m.nv)
        self._e_q, self._e_qd, self._x_qd = self._e_buf[: m.nq], self._e_buf[m.nq:], self._x_buf[m.nq:]
        self._obs_x = self._obs_buffer[: m.nq + m.nv]  # the observation starts with (qpos, qvel)
        assert self.obs_slices["qpos"].start == 0 and self.obs_slices["qvel"].stop == m.nq + m.nv
        # joint-space image of an actuator torque (motor i drives one joint with gear g_i): for the control noise
        self._motor_dof = m.jnt_dofadr[m.actuator_trnid[:, 0]].copy()
        self._motor_gear = m.actuator_gear[:, 0].copy()

    def _initialize_simulation(self):
        options = dict(armature=self._armature, friction=self._friction, offscreen_size=(self.width, self.height))
        if self._xml_file is None:
            model = load_model(self.arm.dof, scene=True, **options)
        else:
            model = conventions.load_user_model(self._xml_file)
            conventions.check_model(model, self.arm.dof, self._xml_file)
            configure_model(model, **options)
        return model, mujoco.MjData(model)

    def _set_action_space(self):
        # float64: the bounds are exactly the ctrlrange the env clips to (MujocoEnv's float32 rounds them)
        low, high = self.model.actuator_ctrlrange[:, 0].copy(), self.model.actuator_ctrlrange[:, 1].copy()
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float64)
        return self.action_space

    @property
    def spec(self):
        """The Gymnasium ``EnvSpec`` (set by ``gym.make``; checked against the id's fixed kwargs)."""
        return self.__dict__.get("_spec")

    @spec.setter
    def spec(self, value):
        if value is not None:
            from .. import ENV_IDS

            checks.check_spec(value, self.arm.dof, self._orientation, ENV_IDS)
            value = conventions.report_spec(value, self.horizon, self.frame_skip)
        self._spec = value

    def _check_q0(self, q0) -> np.ndarray:
        return checks.check_q0(q0, self.model)

    def _resolve(self, spec, rng) -> Target:
        return resolve_target(spec, with_orientation=self._orientation, reach=self.reach, rng=rng)

    def _set_task(self, target: Target):
        old = self.target
        same = (
            old is not None and np.array_equal(old.pos, target.pos)
            and ((old.rot is None and target.rot is None) or (old.rot is not None and target.rot is not None and np.array_equal(old.rot, target.rot)))
        )
        self.target = target
        if same:  # keep the cost object (policies may hold it) when the task does not change
            self.cost.target = target
        else:
            self.cost = ReachCost(
                self.model, target, horizon=self.horizon, dt=self.model.opt.timestep, weights=self._weights,
                qd_limits=self._vlim,
            )
        self.data.mocap_pos[self._target_mocap] = target.pos
        sl = self.obs_slices  # the observation's task entries change only here (the step writes the rest)
        self._obs_buffer[sl["target_pos"]] = target.pos
        if self._orientation:
            self._obs_buffer[sl["target_rot"]] = target.rot.ravel()
        if target.rot is not None:
            quat = np.zeros(4)
            mujoco.mju_mat2Quat(quat, target.rot.ravel())
            self.data.mocap_quat[self._target_mocap] = quat

    def _set_obstacle(self, obstacle):
        m, g = self.model, self._obstacle_geom
        self._obstacle_on = obstacle is not None
        if obstacle is None:
            m.geom_conaffinity[g] = 0
            m.geom_rgba[g, 3] = 0.0
            self.data.mocap_pos[self._obstacle_mocap] = (0.0, 0.0, -5.0)
        else:
            m.geom_conaffinity[g] = 1
            m.geom_rgba[g, 3] = 0.5
            m.geom_size[g, 0] = obstacle.radius
            m.geom_rbound[g] = obstacle.radius
            m.geom_solref[g] = (obstacle.stiffness_time, 1.0)
            self.data.mocap_pos[self._obstacle_mocap] = obstacle.pos

    def _episode_totals(self):
        self._energy_abs = 0.0
        self._energy_sq = 0.0
        self._total_cost = 0.0
        self._diverged = None  # the reason, once the simulation diverged in this episode

    # ------------------------------------------------------------------ public helpers
    def gravity_compensation(self, q=None) -> np.ndarray:
        """(nu,) torques g(q) holding the arm at rest at ``q`` (default: the current posture), N m."""
        q = self.data.qpos.copy() if q is None else np.asarray(q, dtype=float)
        return gravity_compensation(self.model, q, mujoco.MjData(self.model))

    @property
    def step_index(self) -> int:
        """k, the number of 2 ms plant steps taken in this episode."""
        return self._k

    def state(self) -> np.ndarray:
        """(nx,) current state x = (q rad, q_dot rad/s) (a copy)."""
        return np.concatenate([self.data.qpos, self.data.qvel])

    # ------------------------------------------------------------------ Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options`` may hold ``target``, ``q0`` and ``perturbations`` (this episode only).

        Everything is checked before any state changes: if ``reset`` raises, the env, its episode and its
        random generator are exactly as before the call.
        """
        options = checks.check_reset_options(options)
        saved = episode.rng_snapshot(self)
        try:
            Env.reset(self, seed=seed)
            planned = episode.plan_episode(self, options)
        except BaseException:
            episode.rng_restore(self, saved)
            raise
        mujoco.mj_resetData(self.model, self.data)
        obs = self._start(planned)
        info = self._get_reset_info()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def reset_model(self) -> np.ndarray:
        """Start an episode with the default task and perturbations (``reset`` without options); the observation."""
        return self._start(episode.plan_episode(self, {}))

    def _start(self, ep: episode.Episode) -> np.ndarray:
        """Apply a checked episode: task, perturbations, counters, state; returns the observation."""
        self._set_task(ep.target)
        self._set_perturbations(ep.perturbations, ep.torque_std, ep.pulse_bodies)
        self._q0 = ep.q0
        self._k = 0
        self._episode_totals()
        self._mj_messages.clear()
        self.set_state(ep.qpos, ep.qvel)
        return self._get_obs()

    def _set_perturbations(self, pert: Perturbations, torque_std: np.ndarray, bodies: list) -> None:
        self._perturbations = pert
        self._torque_std = torque_std
        self._has_torque_noise = bool(np.any(torque_std))
        self._control_noise = pert.control_noise_std
        self._pulse_bodies = bodies
        self._set_obstacle(pert.obstacle)

    # ------------------------------------------------------------------ copy and pickle
    def __getstate__(self):
        return {**utils.EzPickle.__getstate__(self), "_wam_episode": episode.episode_state(self)}

    def __setstate__(self, state):
        state = dict(state)
        ep = state.pop("_wam_episode", None)
        utils.EzPickle.__setstate__(self, state)
        self._bind_step()  # EzPickle copied the new instance's __dict__, whose bound step belongs to that instance
        if ep is not None:
            episode.restore_episode(self, ep)

    def _get_reset_info(self) -> dict:
        info = {
            "target_pos": self.target.pos.copy(),
            "target_name": self.target.name,
            "x0": self.state(),
            "q0": self._q0.copy(),
            "u_init": self.gravity_compensation(self._q0),
            "horizon": self.horizon,
            "dt": float(self.model.opt.timestep),
        }
        if self.target.rot is not None:
            info["target_rot"] = self.target.rot.copy()
        return info

    def _get_obs(self) -> np.ndarray:
        obs = self._obs_buffer
        sl = self.obs_slices
        obs[sl["qpos"]] = self.data.qpos
        obs[sl["qvel"]] = self.data.qvel
        obs[sl["target_pos"]] = self.target.pos
        if self._orientation:
            obs[sl["target_rot"]] = self.target.rot.ravel()
        obs[-1] = self._k / self.horizon
        return obs.copy()

    def _check_action(self, action) -> np.ndarray:
        return checks.check_action(action, self._ctrl_low, self._ctrl_high)

    def _obstacle_force(self) -> float:
        """Norm of the total contact force between the arm and the obstacle in ``data`` now, N."""
        if self.model.geom_conaffinity[self._obstacle_geom] == 0:
            return 0.0
        total = np.zeros(3)
        f6 = np.zeros(6)
        d = self.data
        for i in range(d.ncon):
            c = d.contact[i]
            if self._obstacle_geom in (c.geom1, c.geom2):
                mujoco.mj_contactForce(self.model, d, i, f6)
                total += c.frame.reshape(3, 3).T @ f6[:3]
        return float(np.linalg.norm(total))

    #: Apply the (nu,) torque ``action`` (N m) for ``frame_skip`` plant steps; Gymnasium's 5-tuple
    #: (:func:`wam_ofc_gym.envs.stepping.step`).
    step = stepping.step

    def _bind_step(self) -> None:
        """``body_quantities=True``: this instance's ``step`` also runs ``mj_rnePostConstraint``; otherwise the
        class's lean step, with no extra call per step (the opt-in costs nothing when off)."""
        if self._body_quantities:
            self.step = types.MethodType(WamReachEnv._step_with_body_quantities, self)
        else:
            self.__dict__.pop("step", None)

    def _step_with_body_quantities(self, action):
        """:meth:`step`, then ``mj_rnePostConstraint`` as MujocoEnv v5 does (``body_quantities=True``): ``cacc``,
        ``cfrc_int`` and ``cfrc_ext`` of ``data`` belong to the state after the step."""
        result = WamReachEnv.step(self, action)  # the class's step, whatever implements it
        mujoco.mj_rnePostConstraint(self.model, self.data)
        return result

    def render(self):
        """A frame of ``render_mode`` (``rgb_array`` (H, W, 3) uint8, ``depth_array`` (H, W) float32 OpenGL depth
        buffer values in [0, 1] (non-linear in distance, as Gymnasium returns them), ``rgbd_tuple`` both,
        ``human`` a window) through Gymnasium's ``MujocoRenderer``; a missing OpenGL
        backend is a ``RuntimeError`` naming ``MUJOCO_GL`` (:func:`~wam_ofc_gym.envs.conventions.render`)."""
        return conventions.render(self)
