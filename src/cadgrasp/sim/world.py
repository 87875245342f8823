"""The PyBullet world of one part: its rigid body, the trial frame and the only unit conversions of the
simulation.

cadgrasp works in mm, g and g*mm^2; PyBullet gets SI (m, kg, kg*m^2, N, s). Everything that crosses
into PyBullet goes through ``M_PER_MM``, ``KG_PER_G`` and ``KGM2_PER_GMM2`` here and nowhere else.

The part is one dynamic body: its collision shape is a convex decomposition of the tessellated
B-rep (V-HACD, built into PyBullet, or CoACD when installed), but its mass, centre of mass and
inertia tensor are the exact B-rep values of ``Part``; hulls overfill holes and pockets, so their
volume would give a wrong mass and a wrong centre of mass.

Trial frame: every trial places the part so that the grasp's tool frame is the world frame (tool +Z,
the approach axis, points up against gravity). That is the pick the planner assumes: it checks the
pull-off force along the axis and the peel torque of the weight about it.
"""
from __future__ import annotations

import contextlib
import hashlib
import os
import tempfile
from dataclasses import dataclass

import numpy as np

from cadgrasp.io.atomic import atomic_path
from cadgrasp.core.errors import InputError
from cadgrasp.core.frames import quaternions_from_matrices
from cadgrasp.core.physics import DEFAULT_ACCELERATION, G

M_PER_MM = 1e-3
KG_PER_G = 1e-3
KGM2_PER_GMM2 = KG_PER_G * M_PER_MM ** 2

#: Solver iterations of the world (vacuum trials: one fixed constraint, no contacts to converge).
WORLD_SOLVER_ITERATIONS = 100

#: Collision margin (m) of the part's hulls and of the gripper. PyBullet gives mesh shapes 1 mm, which
#: Bullet adds outside the hull: every surface of the part sat 1.1 mm proud of the B-rep (a ray test on
#: a one-hull plate), so fingers started "inside" the part and a 2.5 mm wall acted as 4.5 mm. 0.1 mm
#: keeps GJK's rounded-shape contact robust (a zero margin loses ray hits) at a tenth of the error.
COLLISION_MARGIN_M = 1e-4

#: Contact breaking threshold (m): how far apart two shapes may drift, across or along their surfaces,
#: and keep a point in their contact manifold. Bullet's 20 mm default suits metre-sized bodies; on mm
#: parts it kept the points of pad cells 1-20 mm clear of the part, which the contact solver iterates
#: over for nothing (a gripper trial on examples/mounting_plate.step: 50-80 points, 3.4 ms a step; at
#: 0.5 mm 15-48 points, 1 ms), and it kept stale points while a pad slid up to 20 mm along the part, so
#: a slipping grip held on them (caxif_b1_fork_lever, 2F-140 grasp 1: 0.48 mm of slip at 20 mm, lost
#: after 5.2-5.3 mm at 0.5, 1 and 2 mm alike). It must exceed the collision margin.
CONTACT_BREAKING_THRESHOLD_M = 5e-4

#: V-HACD settings. At 1e5 voxels the hulls overfill inside corners by > 1 mm (caxif_as1_lbracket: a
#: 2F-85 finger the planner clears by 5 mm on the exact mesh starts 1.3 mm inside a hull); 1e6 with a low
#: concavity (PyBullet's own default is 0.0025) follows the mesh closely, at ~10x the (cached, once per
#: part) decomposition time.
VHACD_RESOLUTION = 1_000_000
VHACD_CONCAVITY = 0.0005

#: Height (m) of the tool frame's origin in the world; nothing else is in the world, so any value works.
ANCHOR_HEIGHT_M = 1.0


@dataclass(frozen=True)
class SimOptions:
    """Trial settings. Lengths mm, times s, accelerations m/s^2, angles deg.

    The lift follows a trapezoidal velocity profile whose acceleration is the planner's design
    acceleration, so a grasp is loaded with the m * (g + a) the planner promised to carry.
    ``perturb_factor`` scales the lateral force (thesis: m * g). ``lip_friction``, when given, is the friction
    coefficient of every vacuum lip on the part (shear the lip carries = mu x the net pressing force);
    None takes each tool's own (``VacuumTool.friction``, its spec's ``friction_coefficient``).
    ``cup_tilt_deg`` is how far a cup's lip swivels to lie flat on a surface tilted to its axis
    (thesis: "allow cup rotation to match surface"). ``up`` (part frame) is world up of the resting
    pose the part is picked in: gravity acts along -up, the lift and the part's table support go
    along +up and the lateral push is across it; None puts world up along the tool axis.
    """

    timestep_s: float = 1.0 / 240.0
    lift_mm: float = 50.0
    lift_speed_mm_s: float = 250.0
    acceleration: float = DEFAULT_ACCELERATION
    settle_s: float = 0.1
    hold_s: float = 0.25
    perturb_s: float = 0.5
    perturb_factor: float = 1.0
    lip_friction: float | None = None
    cup_tilt_deg: float = 10.0
    grid_mm: float = 0.5
    decomposition: str = "vhacd"
    vhacd_resolution: int = VHACD_RESOLUTION
    vhacd_concavity: float = VHACD_CONCAVITY
    shake_amplitude_mm: float = 10.0
    shake_hz: float = 2.0
    up: tuple | None = None

    def validate(self) -> "SimOptions":
        if self.lip_friction is not None and not (np.isfinite(self.lip_friction) and self.lip_friction > 0):
            raise InputError(f"simulation option lip_friction must be a positive number, got {self.lip_friction}")
        for name in ("timestep_s", "lift_mm", "lift_speed_mm_s", "grid_mm"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise InputError(f"simulation option {name} must be a positive number, got {value}")
        for name in ("acceleration", "settle_s", "hold_s", "perturb_s", "perturb_factor", "cup_tilt_deg",
                     "shake_amplitude_mm", "shake_hz"):
            value = getattr(self, name)
            if not np.isfinite(value) or value < 0:
                raise InputError(f"simulation option {name} must be >= 0, got {value}")
        if not 10_000 <= self.vhacd_resolution <= 64_000_000 or not 0 < self.vhacd_concavity <= 1:
            raise InputError("V-HACD resolution must be 1e4..6.4e7 voxels and concavity in (0, 1]")
        if self.up is not None and (len(self.up) != 3 or not np.isfinite(self.up).all() or not np.any(self.up)):
            raise InputError(f"simulation option up must be three finite numbers, not all zero, got {self.up}")
        if self.decomposition not in ("vhacd", "coacd"):
            raise InputError(f"unknown convex decomposition {self.decomposition!r} (vhacd or coacd)")
        return self

    def steps(self, seconds: float) -> int:
        return max(1, int(round(seconds / self.timestep_s)))


def lift_profile(options: SimOptions) -> np.ndarray:
    """Height (m) of the tool at the end of each step of the lift: accelerate at ``acceleration``,
    cruise, decelerate, so the peak vertical acceleration is exactly the planner's."""
    height = options.lift_mm * M_PER_MM
    a = options.acceleration
    v = options.lift_speed_mm_s * M_PER_MM
    if a <= 0:  # quasi-static lift
        n = options.steps(height / v)
        return np.linspace(height / n, height, n)
    t_acc = v / a
    if a * t_acc ** 2 > height:  # never reaches cruise speed: triangular profile
        t_acc = np.sqrt(height / a)
        v = a * t_acc
    t_cruise = (height - a * t_acc ** 2) / v
    total = 2 * t_acc + t_cruise
    t = np.arange(1, options.steps(total) + 1) * options.timestep_s
    t = np.minimum(t, total)
    z = np.where(t < t_acc, 0.5 * a * t ** 2,
                 np.where(t < t_acc + t_cruise, 0.5 * a * t_acc ** 2 + v * (t - t_acc),
                          height - 0.5 * a * (total - t) ** 2))
    return z


def principal_frame(inertia_gmm2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Principal moments (3,) g*mm^2 and the rotation (3, 3, right-handed) whose columns are the axes."""
    sym = 0.5 * (np.asarray(inertia_gmm2, dtype=float) + np.asarray(inertia_gmm2, dtype=float).T)
    moments, axes = np.linalg.eigh(sym)
    if np.linalg.det(axes) < 0:
        axes[:, 2] *= -1
    # A degenerate or numerically negative moment would make Bullet's solver blow up.
    floor = max(float(moments.max()) * 1e-6, 1e-12)
    return np.maximum(moments, floor), axes


@contextlib.contextmanager
def quiet_fds(fds=(1, 2)):
    """Silence file descriptors (stdout, stderr) while C code prints to them: PyBullet's banner on
    import and connect, V-HACD's progress. Python-level redirection cannot catch those."""
    saved = []
    try:
        for fd in fds:
            try:
                saved.append((fd, os.dup(fd)))
            except OSError:  # nothing open there to silence
                continue
        with open(os.devnull, "w") as devnull:
            for fd, _ in saved:
                os.dup2(devnull.fileno(), fd)
            yield
    finally:
        _flush_c_stdio()  # what C buffered while silenced must not reach the terminal afterwards
        for fd, copy in saved:
            os.dup2(copy, fd)
            os.close(copy)


def _flush_c_stdio() -> None:
    try:
        import ctypes

        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # no C library to flush
        pass


def pybullet_module():
    """``pybullet``, imported without its build-time banner on stderr."""
    import sys

    if "pybullet" not in sys.modules:
        with quiet_fds():
            import pybullet  # noqa: F401
    return sys.modules["pybullet"]


def _cache_dir() -> str:
    base = os.environ.get("CADGRASP_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "cadgrasp")
    return os.path.join(base, "hulls")


def _mesh_key(vertices: np.ndarray, faces: np.ndarray, method: str) -> str:
    digest = hashlib.sha1()
    digest.update(method.encode())
    digest.update(np.ascontiguousarray(vertices, dtype=np.float64).tobytes())
    digest.update(np.ascontiguousarray(faces, dtype=np.int64).tobytes())
    return digest.hexdigest()


def _vhacd(vertices_m: np.ndarray, faces: np.ndarray, resolution: int, concavity: float) -> list[np.ndarray]:
    import trimesh

    with tempfile.TemporaryDirectory(prefix="cadgrasp-vhacd-") as folder:
        source, target = os.path.join(folder, "in.obj"), os.path.join(folder, "out.obj")
        trimesh.Trimesh(vertices_m, faces, process=False).export(source)
        pybullet = pybullet_module()
        with quiet_fds((1,)):
            pybullet.vhacd(source, target, os.path.join(folder, "log.txt"), resolution=int(resolution),
                           concavity=float(concavity), maxNumVerticesPerCH=64)
        if not os.path.exists(target):
            return []
        return _obj_hulls(target)


def _obj_hulls(path: str) -> list[np.ndarray]:
    """Vertex arrays of each ``o`` object of a V-HACD output file."""
    hulls, current, vertices = [], [], []
    with open(path, encoding="utf-8", errors="replace") as handle:
        for line in handle:
            if line.startswith("o ") and current:
                hulls.append(np.array(current))
                current = []
            elif line.startswith("v "):
                xyz = [float(v) for v in line.split()[1:4]]
                vertices.append(xyz)
                current.append(xyz)
    if current:
        hulls.append(np.array(current))
    return [h for h in hulls if len(h) >= 4]


def _coacd(vertices_m: np.ndarray, faces: np.ndarray) -> list[np.ndarray]:
    try:
        import coacd
    except ImportError:
        raise InputError("--decomposition coacd needs the coacd package (pip install coacd)") from None
    coacd.set_log_level("error")
    parts = coacd.run_coacd(coacd.Mesh(vertices_m, faces), threshold=0.05, max_convex_hull=32,
                            preprocess_resolution=30, mcts_iterations=60, mcts_max_depth=2, mcts_nodes=12)
    return [np.asarray(v, dtype=float) for v, _ in parts if len(v) >= 4]


def convex_hulls(mesh, method: str = "vhacd", resolution: int = VHACD_RESOLUTION,
                 concavity: float = VHACD_CONCAVITY) -> tuple[list[np.ndarray], list[str]]:
    """Convex pieces (vertex arrays in m, part frame) of a mesh in mm; cached on disk by mesh, method
    and V-HACD settings."""
    warnings = []
    vertices_m = np.asarray(mesh.vertices, dtype=float) * M_PER_MM
    faces = np.asarray(mesh.faces, dtype=np.int64)
    # Resolution 1e5 with PyBullet's concavity 0.0025 is keyed by the method alone (as the caches made
    # before the settings were part of the key are).
    old = method == "coacd" or (resolution == 100000 and concavity == 0.0025)
    tag = method if old else f"{method}-{int(resolution)}-{concavity:g}"
    key = _mesh_key(vertices_m, faces, tag)
    cache = os.path.join(_cache_dir(), key + ".npz")
    if os.path.exists(cache):
        try:
            with np.load(cache) as data:
                return [data[k] for k in sorted(data.files, key=lambda s: int(s[1:]))], warnings
        except (OSError, ValueError, KeyError):
            pass  # a damaged cache entry is recomputed
    hulls = _coacd(vertices_m, faces) if method == "coacd" else _vhacd(vertices_m, faces, resolution, concavity)
    if not hulls:
        warnings.append(f"{method} gave no convex pieces; the part collides as its convex hull")
        hulls = [vertices_m]
    try:
        with atomic_path(cache, ".npz", make_folder=True) as tmp:
            np.savez(tmp, **{f"h{i}": h for i, h in enumerate(hulls)})
    except OSError:
        pass  # the cache is an optimisation only
    return hulls, warnings


def part_hulls(part, options: SimOptions) -> tuple[list[np.ndarray], list[str]]:
    """The convex pieces (m, part frame) of a part's collision shape under ``options``, and warnings."""
    return convex_hulls(part.mesh, options.decomposition, options.vhacd_resolution, options.vhacd_concavity)


class PartWorld:
    """A DIRECT PyBullet client holding one part as a free rigid body, reused trial after trial."""

    def __init__(self, part, options: SimOptions | None = None, friction: float = 1.0, hulls=None):
        """``part``: a ``Part`` or a ``runner.SimPart`` (mesh, mass, centre_of_mass, inertia); ``hulls``:
        its convex pieces (list of (k, 3) float, m) when already known, else decomposed (and cached) here."""
        import trimesh

        pybullet = pybullet_module()
        from pybullet_utils.bullet_client import BulletClient

        self.options = (options or SimOptions()).validate()
        self.part = part
        with quiet_fds():  # "argv[0]=" from C
            self.p = BulletClient(connection_mode=pybullet.DIRECT)
        self.p.setPhysicsEngineParameter(fixedTimeStep=self.options.timestep_s, numSolverIterations=WORLD_SOLVER_ITERATIONS,
                                         contactBreakingThreshold=CONTACT_BREAKING_THRESHOLD_M)
        self.p.setGravity(0, 0, -G)
        self.lift_axis = np.array([0.0, 0.0, 1.0])  # world up: gravity along -lift_axis (see place)
        self.mass_kg = part.mass * KG_PER_G
        self.com_m = np.asarray(part.centre_of_mass, dtype=float) * M_PER_MM
        moments, self.principal = principal_frame(part.inertia)
        self.inertia_kgm2 = moments * KGM2_PER_GMM2
        if hulls is None:
            hulls, self.warnings = part_hulls(part, self.options)
        else:
            self.warnings = []
        self.hulls = hulls
        # All pieces in one OBJ, one object each: PyBullet makes a compound of one convex hull per
        # object. (createCollisionShapeArray keeps only the first 16 pieces: the fork lever's 39 hulls
        # became 16, and fingers closed through the missing ones.)
        self._folder = tempfile.TemporaryDirectory(prefix="cadgrasp-sim-")
        obj = os.path.join(self._folder.name, "hulls.obj")
        with open(obj, "w", encoding="utf-8") as handle:
            base = 1
            for i, hull in enumerate(self.hulls):
                # PyBullet hulls only the vertices its OBJ faces use, so each object needs its faces.
                piece = trimesh.convex.convex_hull(hull)
                handle.write(f"o hull{i}\n")
                handle.writelines(f"v {x:.9g} {y:.9g} {z:.9g}\n" for x, y, z in piece.vertices)
                handle.writelines(f"f {a + base} {b + base} {c + base}\n" for a, b, c in piece.faces)
                base += len(piece.vertices)
        shape = self.p.createCollisionShape(pybullet.GEOM_MESH, fileName=obj)
        principal_q = quaternions_from_matrices(self.principal[None])[0]
        self.body = self.p.createMultiBody(
            baseMass=self.mass_kg, baseCollisionShapeIndex=shape,
            baseInertialFramePosition=self.com_m.tolist(), baseInertialFrameOrientation=principal_q.tolist(),
            basePosition=[0, 0, 0])
        # The inertia is the B-rep's, not the hulls'.
        self.p.changeDynamics(self.body, -1, localInertiaDiagonal=self.inertia_kgm2.tolist(),
                              lateralFriction=friction, linearDamping=0.0, angularDamping=0.0,
                              collisionMargin=COLLISION_MARGIN_M)

    def close(self) -> None:
        try:
            self.p.disconnect()
        except Exception:  # noqa: BLE001 - already gone
            pass
        self._folder.cleanup()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # Frames. R_tool: columns = tool axes in the part (STEP) frame; origin_mm: tool origin there.
    def place(self, origin_mm: np.ndarray, r_tool: np.ndarray) -> None:
        """Put the part at rest so that the tool frame (origin_mm, r_tool) is the world frame at the anchor."""
        self.r_world_part = r_tool.T
        self.t_world_part = -r_tool.T @ (np.asarray(origin_mm, float) * M_PER_MM) + [0, 0, ANCHOR_HEIGHT_M]
        if self.options.up is not None:  # the pose's up, seen from the tool: gravity turns with it
            up = self.r_world_part @ np.asarray(self.options.up, dtype=float)
            self.lift_axis = up / np.linalg.norm(up)
            self.p.setGravity(*(-G * self.lift_axis))
        com_world = self.r_world_part @ self.com_m + self.t_world_part
        q = quaternions_from_matrices((self.r_world_part @ self.principal)[None])[0]
        self.p.resetBasePositionAndOrientation(self.body, com_world.tolist(), q.tolist())
        self.p.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0])

    def to_world(self, point_mm: np.ndarray) -> np.ndarray:
        """A point of the part frame (mm) in the world at the placement (m)."""
        return self.r_world_part @ (np.asarray(point_mm, float) * M_PER_MM) + self.t_world_part

    def in_com_frame(self, point_mm: np.ndarray) -> np.ndarray:
        """A point of the part frame (mm) in the body's inertial frame (m), as constraints want it."""
        return self.principal.T @ (np.asarray(point_mm, float) * M_PER_MM - self.com_m)

    def com_frame_rotation(self, r_part: np.ndarray) -> np.ndarray:
        """A rotation given in the part frame, expressed in the body's inertial frame."""
        return self.principal.T @ r_part

    def com_world(self) -> np.ndarray:
        return np.asarray(self.p.getBasePositionAndOrientation(self.body)[0])

    def part_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Current (rotation world<-part frame, translation m) of the part frame."""
        pos, q = self.p.getBasePositionAndOrientation(self.body)
        r_com = np.array(self.p.getMatrixFromQuaternion(q)).reshape(3, 3)
        r = r_com @ self.principal.T
        return r, np.asarray(pos) - r @ self.com_m
