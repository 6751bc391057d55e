"""The one layout of the compiled engine: the tables of the integer program ``iw`` and the float
workspace ``fw`` that :mod:`.program` writes and the step kernel reads, the codes of every
supported part, and the tables of the 1-DOF closed loop (:mod:`.loop_kernels`).

``iw`` (int64) starts with a header (``H_*`` slots: sizes, table offsets, flags, run state and
the fw offsets ``H_F_*`` of the work arrays), then the tables, one row of fixed width per item:
frames (``FR_*``), parent joints (``JA_*``: addresses of Pinocchio's buffers), task maps
(``TK_*``), reference terms (``RT_*``), levels (``LV_*``) and manifolds (``MN_*``). ``fw``
(float64) starts with the float header (``F_*``), then parameters, per-run state, scratch and
the outputs (command, channels). Matrices are row-major.

numba keys its on-disk cache of a module's kernels on that module's source file alone, while
these kernels inline each other across the engine's modules (and the plants' right-hand sides)
and freeze these constants: importing this module drops every cached kernel older than one of
the sources it is built from (:func:`drop_stale_caches`, :data:`KERNEL_SOURCES`), so an edit
never runs with stale compiled code, and an edit of the loop does not recompile the step kernel.
"""

from __future__ import annotations

from pathlib import Path

#: the modules whose numba kernels form the controller step kernel (and this layout)
STEP_MODULES = ("layout", "memory", "linalg", "kinematics", "manifolds", "couplings", "laws",
                "hierarchy", "limited", "kernels")
#: the plants' compiled right-hand sides and their integrator, which the 1-DOF loop inlines
PLANT_SOURCES = ("../sim/integrators.py", "../plants/piezo.py", "../plants/axis.py",
                 "../environment/contact.py")
#: cache files (relative to this folder, by module) -> the sources their kernels are built from
#: (``manifolds/frame.py``: the chart coefficients the step compiles from the reference);
#: the 1-DOF loop calls the step kernel by address (:func:`.memory.call_step`), so it does not
#: depend on the step's modules
KERNEL_SOURCES: dict[str, tuple[str, ...]] = {
    **{f"__pycache__/{m}": (*(f"{d}.py" for d in STEP_MODULES), "../manifolds/frame.py",
                             "../manifolds/mode_rule.py")
       for m in STEP_MODULES},
    "__pycache__/loop_kernels": ("layout.py", "memory.py", "loop_kernels.py", *PLANT_SOURCES),
    "__pycache__/world_kernels": ("layout.py", "memory.py", "loop_kernels.py", "world_kernels.py",
                                  "../sim/bilateral_world.py", "../environment/operator.py",
                                  *PLANT_SOURCES),
    "../sim/__pycache__/integrators": PLANT_SOURCES,
}


def drop_stale_caches() -> int:
    """Remove the cached kernels (default cache folders ``__pycache__`` beside the sources) that
    are older than one of the sources :data:`KERNEL_SOURCES` lists for them; returns how many
    were removed."""
    here = Path(__file__).parent
    removed = 0
    try:
        for cache, sources in KERNEL_SOURCES.items():
            stamps = [(here / p).stat().st_mtime for p in sources if (here / p).exists()]
            newest = max(stamps, default=0.0)
            pattern = here / f"{cache}.*.nb[ic]"
            for f in pattern.parent.glob(pattern.name):
                if f.stat().st_mtime < newest:
                    f.unlink(missing_ok=True)
                    removed += 1
    except OSError:  # a read-only installation, or a concurrent removal: nothing to do
        pass
    return removed


drop_stale_caches()

# ---- frame table (one row of FR_W ints per frame used by a task) ------------------------------
FR_JOINT = 0  # row of the joint address table (parent joint of the frame)
FR_COLS = 1  # iw offset of nv ints: 1 where the column is in the frame's support
FR_PLACE = 2  # fw offset of iMf: rotation (9, row-major), translation (3), then the model's gravity
#              (3, world: pin_model.gravity's linear part where JA_A is data.a_gf, else zeros)
FR_OUT = 3  # fw offset of the outputs: p (3), R (9, row-major), J6 (6 x nv, row-major), a6 (6)
FR_W = 4
# ---- joint address table (one row per parent joint) ----------------------------------------------
JA_R = 0  # address of oMi[i].rotation (3 x 3, column-major)
JA_P = 1  # address of oMi[i].translation (3,)
JA_V = 2  # address of data.v[i].vector ([linear; angular], joint frame)
JA_A = 3  # address of data.a_gf[i].vector (the rigid-body step's rnea: a = a_gf + R^T g) or of
#          data.a[i].vector (after computeAllTerms, with zero gravity in FR_PLACE)
JA_W = 4
# ---- task table ---------------------------------------------------------------------------------
TK_TYPE = 0
TK_DIM = 1
TK_FA = 2  # frame row (or -1)
TK_FB = 3  # second frame row (FrameDistance) or -1
TK_PF = 4  # fw offset of float parameters
TK_PI = 5  # iw offset of int parameters
TK_W = 6
T_JOINT = 0  # int params: the joint indices (dim)
T_POSITION = 1  # float params: S (dim x 3, row-major)
T_ORIENTATION = 2  # float params: R_0 (9, row-major)
T_POSE = 3  # float params: R_0
T_PLANE = 4  # float params: normal (3), point (3)
T_DISTANCE = 5  # float params: distance
T_AXIS = 6  # float params: axis (3), B (2 x 3, row-major)
# ---- reference term table --------------------------------------------------------------------------
RT_TYPE = 0
RT_DIM = 1
RT_PF = 2  # fw offset of float parameters
RT_N = 3  # number of breakpoints (splines) else 0
RT_W = 4
R_CONSTANT = 0  # value (dim)
R_SINUSOID = 1  # offset, amplitude, omega, phase (dim each)
R_CIRCLE = 2  # center (dim), radius, omega, phase, u (dim), w (dim)
R_RAMP = 3  # start (dim), end (dim), t0, duration
R_SPLINE = 4  # times (m), first point (dim), last point (dim), coefficients (4, m - 1, dim)
# ---- task status codes (returned; the Python side raises the matching error) ----------------------
TASK_OK = 0
TASK_NEAR_PI = 1  # FrameOrientation: the SO(3) chart is singular
TASK_COINCIDE = 2  # FrameDistance: the two origins coincide

# ---- integer header iw[0:H_SIZE] ---------------------------------------------------------------
H_NV = 0
H_NQ = 1
H_NLEV = 2
H_NFRAMES = 3
H_O_FRAMES = 4
H_O_JOINTS = 5
H_O_TASKS = 6
H_O_TERMS = 7
H_O_LEVELS = 8
H_O_MANS = 9
H_ADDR_M = 10
H_ADDR_NLE = 11
H_ADDR_J = 12
H_ADDR_G = 13
H_FF = 14  # FF_FULL, FF_GRAVITY, FF_NONE
H_VEL_MEASURED = 15
H_EST = 16
H_EST_FF = 17
H_EST_DRIFT = 18
H_ACT = 19
H_SAT = 20
H_NU = 21
H_FORCE_USED = 22
H_KMAX = 23
H_NCH = 24
H_CH_CMD = 25  # iw offset: n_cmd, then (slot u, slot u_req) pairs
H_CH_TAU = 26  # iw offset: n_tau, then slots
H_CH_SAT = 27
H_CH_FAULT = 28
# mutable state and step outputs
H_FIRST = 29
H_HAS_TPREV = 30
H_DOB_HAS_V = 31
H_DOB_HAS_Z = 32
H_DOB_HAS_N = 33
H_ERR_TASK = 34  # task row that failed (TASK_ERROR)
H_SATURATED = 35
H_MODEL = 36  # MODEL_PINOCCHIO or MODEL_CONSTANT
H_KNOWN = 37  # MODEL_CONSTANT: 1 if it has a known force n = K q + B v
H_NF_SIG = 38  # components of the force signal the manifolds read (3 or 1; 0: none)
# addresses of the kernel's blocks compiled on their own, on first use (:mod:`.parts`; 0: unused)
H_ADDR_FRAMES = 39  # frame kinematics (kinematics.eval_frames)
H_ADDR_TASK = 40  # task maps other than JointTask (kinematics.eval_task)
H_ADDR_INTER = 41  # the InteractionManifold family (manifolds.eval_interaction)
H_ADDR_HIER = 42  # the hierarchy other than one scalar joint level (hierarchy.hierarchy)
H_ADDR_MODEL = 43  # M, P = M^-1 and n of a RigidBodyModel from Pinocchio (kernels.model_terms)
H_ADDR_TERMS = 44  # Circle, Ramp and Waypoints reference terms (kinematics._other_term)
H_ADDR_LIMITS = 45  # a LimitedController's limits and torque box (limited.limited_c)
H_COMMIT_ONLY = 46  # 1: the step kernel only commits (kernels.commit_kernel, after a rank report)
H_ADDR_MANIFOLD = 47  # every manifold (manifolds.eval_manifold), bound for every program
H_ADDR_EST = 48  # the estimator's block (estimators: a DisturbanceObserver's or an
#                  EquivalentControlEstimate's; 0: ExactModel, NoEstimate)
H_SIZE = 49
# ---- float header fw[0:F_SIZE] and fw offsets kept in the int header --------------------------
F_T = 0
F_RANK_TOL = 1
F_DAMPING = 2
F_EST_G = 3
F_T_PREV = 4
F_NORM_BOUND = 5
F_DT = 6
F_ERR_VALUE = 7  # the angle of a FrameOrientation near pi
F_SIZE = 8
H_F_M = H_SIZE + 0
H_F_P = H_SIZE + 1
H_F_N = H_SIZE + 2
H_F_L = H_SIZE + 3  # nv x nv scratch
H_F_W = H_SIZE + 4  # nv x nv scratch
H_F_V = H_SIZE + 5  # velocity estimate of this step
H_F_TAU_PREV = H_SIZE + 6
H_F_U_PREV = H_SIZE + 7
H_F_TAU = H_SIZE + 8
H_F_NT = H_SIZE + 9  # two nv x nv buffers (current and next projector)
H_F_C = H_SIZE + 10  # nv x kmax
H_F_X = H_SIZE + 11  # kmax x nv
H_F_Y = H_SIZE + 12  # kmax x nv
H_F_A = H_SIZE + 13  # kmax x kmax (and three more: L, W, V)
H_F_VK = H_SIZE + 14  # 12 vectors of kmax (r, f, eigenvalues, d, e, tmp, b, z, 3 x band)
H_F_U = H_SIZE + 15
H_F_UREQ = H_SIZE + 16
H_F_TAU_APP = H_SIZE + 17
H_F_CH = H_SIZE + 18
H_F_SC = H_SIZE + 19  # 64 floats of task scratch
H_F_DOB = H_SIZE + 20  # z, v_prev, n_prev, tau_dis, z_new, n_ff (nv each)
H_F_GAIN = H_SIZE + 21  # GainActuation gains (nv)
H_F_CLIP = H_SIZE + 22  # lower (n_u), upper (n_u)
H_F_AINV = H_SIZE + 23  # kmax x kmax
H_F_MODEL = H_SIZE + 24  # MODEL_CONSTANT: M, P = M^-1, K, B (nv x nv each)
H_LIMITS = H_SIZE + 25  # iw offset of the limit block (LM_*), 0: no limits (a plain controller)
H_CONSTRAINED = H_SIZE + 26  # iw offset of the constrained-model block (CB_*), 0: none
H_SIZE_ALL = H_SIZE + 27
# ---- enums ---------------------------------------------------------------------------------------
FF_FULL = 0
FF_GRAVITY = 1
FF_NONE = 2
EST_EXACT = 0
EST_NONE = 1
EST_EQUIVALENT = 2
EST_DOB = 3
ACT_DIRECT = 0
ACT_GAIN = 1
ACT_CONSTRAINED = 2  # ConstrainedActuation: tau_a = S_a (tau + J_phi^T mu) (.constrained_model)
SAT_NONE = 0
SAT_NORM = 1
SAT_CLIP = 2
LAW_LINEAR = 0
LAW_RELAY = 1
LAW_BOUNDARY = 2
LAW_FINITE = 3
LAW_SUPER_TWISTING = 4
MK_TRACKING = 0
MK_INTERACTION = 1
MK_FORCE_LIMIT = 2
MK_POSITION_COUPLING = 3  # bilateral couplings (couplings.py): no task map, a row over q
MK_FORCE_COUPLING = 4
MODEL_PINOCCHIO = 0  # M, b + g, Jacobians read from Pinocchio's Data (RigidBodyModel)
MODEL_CONSTANT = 1  # constant M and P, n = K q + B v (ConstantInertiaModel)
MODEL_CONSTRAINED = 2  # ConstrainedRigidBodyModel: P = N_phi M^-1, a0 (.constrained_model)
RATE_VELOCITY = 0
RATE_DIFFERENCE = 1
EST_ESTIMATE = 0  # the phases of an estimator's block (estimators): this step's estimate,
EST_COMMIT = 1  # and its commit after a successful step
# ---- level table ---------------------------------------------------------------------------------
LV_DIM = 0
LV_MAN0 = 1
LV_NMAN = 2
LV_LAW = 3
LV_F_LAW = 4  # D (k) | K (k) | K (k), phi (k) | rho, delta | k1 (k), k2 (k), w (k), w_new (k)
LV_F_SIGMA = 5  # k
LV_F_J = 6  # k x nv
LV_F_DRIFT = 7  # k
LV_F_JP = 8  # k x nv
LV_F_D = 9  # k: disturbance, then target
LV_F_SPREV = 10  # k: sigma_{k-1} committed
LV_HAS_SPREV = 11
LV_F_OVR = 12  # k: sigma_{k-1} used this step
LV_F_EST = 13  # ff (k), du (k), ff_new (k), du_new (k), JPn (k)
LV_HAS_FF = 14
LV_HAS_DU = 15
LV_CH_SIGMA = 16  # iw offset of k slots
LV_CH_RANK = 17
LV_RANK = 18  # committed rank loss (for the change report)
LV_LOST = 19  # this step
LV_CHANGED = 20
LV_F_RATIO = 21  # fw slot: a / scale of a scalar level (the Python side recomputes others)
LV_F_ASTORE = 22  # k x k: A of this step (for the warning's eigenvalue ratio), then scale
LV_KNOWN = 23  # this step: sigma_{k-1} is known (stored or given by a manifold)
LV_SEL = 24  # 1: J is a selection of joints (JointTask rows), indices at LV_I_SEL
LV_I_SEL = 25
LV_W = 26
# ---- manifold table ------------------------------------------------------------------------------
MN_KIND = 0
MN_TASK = 1  # task row index
MN_DIM = 2
MN_ROW = 3  # first row in the level
MN_REF0 = 4
MN_NREF = 5
MN_F_G = 6
MN_RATE = 7
MN_F_S = 8  # per-manifold floats: x, jdv, r, rd, rdd, e, ed, e_prev, g (force limit: r_{k-1}),
#             sigma_pos, sigma_force, spos_prev, sforce_prev (k each), fr, frd, frdd (nf each),
#             lost_since
MN_HAS_EPREV = 9
MN_CH_E = 10  # iw offset of k slots
MN_CH_REF = 11
MN_CH_G = 12  # (force limit: sigma_F)
MN_CH_FREF = 13  # iw offset of nf slots (force limit: F_r)
MN_CH_CONTACT = 14  # (force limit: force_mode)
MN_F_FMAP = 15  # k x 3
MN_F_COMPL = 16  # k
MN_NF = 17
MN_I_FAXES = 18  # iw offset of nf ints
MN_FREF0 = 19
MN_NFREF = 20
MN_F_ADM = 21  # nf
MN_HAS_KS = 22
MN_F_KS = 23  # k
MN_F_SW = 24  # interaction: f_on, f_off, lost_time; force limit: eta_F D_F, delta_x, delta_F
MN_MODE = 25
MN_HAS_LOST = 26
MN_HAS_SPOS = 27
MN_HAS_SFORCE = 28
MN_OVR_VALID = 29
MN_W = 30
# the bilateral couplings (couplings.py) use these fields of a manifold row: MN_F_G (C_x | K_F,
# B_v), MN_F_FMAP (its row over q: a | the velocity row c), MN_F_COMPL (the damped row), MN_NF
# (forces), MN_I_FAXES (2 nf ints: each force's and each integral's index j in the step's F, which
# holds value F[2 j] and presence F[2 j + 1] of every scalar signal the program reads), MN_F_ADM
# (the nf coefficients b_j), MN_F_S (state: the integral, m(q(0))), MN_HAS_EPREV (m(q(0)) is set)
# and, on a compound constrained model (bilateral-xy's handle, :mod:`.constrained_model`), the task
# terms w . (x(q) - x_0) of their coordinates: MN_I_TERMS the iw offset of 2 task rows (the position
# coupling's coordinate | the force coupling's velocity and damped coordinates; -1: none),
# MN_F_TERMS the fw offset of m_t(q(0)) then per coordinate w (k), x_0 (k), x (k), J (k x nv), J' v (k)
MN_I_TERMS = MN_NREF
MN_F_TERMS = MN_F_KS
# ---- limit block (LimitedController, :mod:`.limited`; one block at iw[H_LIMITS]) ---------------
LM_N = 0  # number of limits
LM_O_ROWS = 1  # iw offset of the limit rows (LR_W each)
LM_O_VLEV = 2  # iw offset of the virtual level table: the limit level, then every level (LV_W)
LM_O_VSRC = 3  # iw offset of the virtual levels' buffers (VS_W each)
LM_CH_NACT = 4
LM_CH_RANK = 5
LM_CH_NBOUND = 6
LM_CH_LOSS = 7  # iw offset of nlev slots (limit_loss_<level>)
LM_F = 8  # fw offset of the limit and box floats (limited._offsets, limited._box_offsets)
LM_F_TL = 9  # fw offset of tau_max (nv), -1: no torque limit
LM_RATE = 10  # fw slot of the rate limit rho [N m/s] (inf: none)
LM_BOX_TOL = 11  # fw slots of control.limited's BOX_TOL, RATE_TOL and REDUCED_RANK_TOL
LM_RATE_TOL = 12
LM_REDUCED_TOL = 13
LM_I_ACT = 14  # iw offset of n ints: a list of limit indices
LM_I_FIX = 15  # iw offset of nv ints: the joints fixed at a bound, in order
LM_I_FREE = 16  # iw offset of nv ints: the joints left free
LM_I_WAS = 17  # iw offset of n ints: the limits active before this step
LM_ADDR_BOX = 18  # address of the ``limited_box`` block (limited_box.box_c, :mod:`.parts`)
LM_W = 19
# ---- limit rows ----------------------------------------------------------------------------------
LR_TASK = 0  # task row index
LR_KIND = 1  # 0: position (sigma = G e + e'), 1: velocity (sigma = e)
LR_F = 2  # fw offset of 13 floats: sign, bound, G, D, activation, delta, then x, J' v, e, sigma
#                (this step), reach, priority, inset (engine/limited.py REACH, PRIORITY, INSET)
LR_CH_GAP = 3
LR_CH_ACT = 4
LR_ACTIVE = 5  # the mode (run state)
LR_W = 6
# ---- virtual level buffers (one row per virtual level) -------------------------------------------
VS_J = 0  # fw offsets of the full J (k x nv), J P (k x nv) and target (k) the level solves for
VS_JP = 1
VS_T = 2
VS_TINC = 3  # the target of the increment tau - tau_{k-1} (k)
VS_RJ = 4  # reduced J_f (k x nf), J_f P_f (k x nf), target (k)
VS_RJP = 5
VS_RT = 6
VS_W = 7

# ---- constrained-model block (ConstrainedRigidBodyModel, :mod:`.constrained_model`) -----------
CB_ADDR_RIGID = 0  # address of the rigid-body model block (kernels.model_terms: M, M^-1, n)
CB_ADDR_MANIFOLD = 1  # address of the manifolds' block (manifolds.eval_manifold), which the
#                       constrained one wraps (J a0 added to each manifold's drift rows)
CB_FA = 2  # frame rows of the loop closure's two tips (phi = p_a - p_b)
CB_FB = 3
CB_M = 4  # constraint dimension m (2)
CB_NA = 5  # actuated joints n_a (ConstrainedActuation; 0: none)
CB_O_ACT = 6  # iw offset of the actuated velocity indices (n_a), then the passive ones (m)
CB_F = 7  # fw offset: phi (m), J (m x nv), Jdot_v (m), L (m x m), Jt (nv x m), MiJt (nv x m),
#           a0 (nv), mu (m), tau' (nv) (nv: CB_NM)
CB_NM = 8  # the five-bar's velocities nm (its program's nv, or the first nm of a compound model's)
CB_ADDR_FRAMES = 9  # a compound model: the frames block's address (H_ADDR_FRAMES: the wrapper)
CB_F_MASS = 10  # a compound model: fw offset of the other velocities' masses (nv - nm)
CB_W = 11

# ---- return codes ------------------------------------------------------------------------------
OK = 0
FAULT_MEASUREMENT = 1
FAULT_COMMAND = 2
TASK_ERROR = 16  # + the task status (TASK_*)
RANK_CHANGED = 64  # added to OK when a level's rank loss changed




def manifold_scratch_size(k: int, nf: int) -> int:
    """Floats of per-manifold scratch and state at ``MN_F_S`` (k task rows, nf force axes)."""
    return 13 * k + 3 * nf + 1


# ==== the 1-DOF closed loop (loop_kernels): world, sensors and timing around the step ============
# ---- ci: integer configuration -------------------------------------------------------------------
CI_POS = 0  # sensor index of the position
CI_VEL = 1  # sensor index of the velocity, -1: backward difference of the position
CI_FORCE = 2  # sensor index of the force signal the manifolds read, -1: none
CI_RHS = 3  # identifier of the plant rhs (integrators.rhs_by_kind)
CI_NSENS = 4
CI_NTICKS = 5  # sensor ticks per control period
CI_NSUB = 6  # RK4 steps per tick
CI_FINE = 7  # record every integration step
CI_CONTACT = 8  # the world has a contact
CI_NFAULT = 9  # rows of the fault table
CI_SIZE = 10
# ---- cp: float configuration ---------------------------------------------------------------------
CP_TC = 0  # simulator control period [s] (t_k = k T_c)
CP_H = 1  # integration step [s]
CP_V0 = 2  # controller's initial velocity [m/s]
CP_XE = 3  # contact x_e [m]
CP_KE = 4  # contact k_e [N/m]
CP_CE = 5  # contact c_e [N s/m]
CP_TON = 6  # contact t_on [s]
CP_SIZE = 7
#: signals of a OneDofWorld a sensor may read
SIG_X = 0
SIG_V = 1
SIG_FE = 2
SIG_UP = 3
SIG_H = 4
# ---- st: run-time state of the loop (the controller's is in iw / fw) ------------------------------
S_Q_PREV = 0
S_HAS_Q_PREV = 1
S_HAS_LAST = 2  # a step has succeeded (last channels exist)
S_FAULT1_T = 3  # time of the first non-finite measurement (NaN: none)
S_FAULT2_T = 4  # time of the first non-finite command (NaN: none)
S_STOP_K = 5  # the control step at which loop_run stopped for Python (rank report, task error)
S_CODE = 6  # the step kernel's code there
S_SIZE = 7
# ---- sensor tables -------------------------------------------------------------------------------
SP_NOISE = 0  # noise RMS
SP_QUANT = 1  # quantization step
SP_AVG = 2  # 1: average over the control period
SP_SIZE = 3
SS_LAST = 0  # latest sample
SS_SUM = 1  # running sum of the averaging window
SS_COUNT = 2  # samples in the window
SS_POS = 3  # next noise value
SS_SIZE = 4
# ---- loop_run return codes -----------------------------------------------------------------------
LOOP_DONE = 0
LOOP_FAULT_AT_FIRST_STEP = 1  # the reference then records only the fault channel: rerun it there
LOOP_STOPPED = 2  # the step returned a code Python handles (S_CODE at step S_STOP_K)

