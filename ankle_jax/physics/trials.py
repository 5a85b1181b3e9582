"""A subject's own walking: OpenSim trials (IK + ID, optionally GRF) or C3D trials cut into strides.

Input: OpenSim's inverse kinematics (``*_ik.mot``: ``ankle_angle_r`` in degrees, header
``inDegrees=yes``), inverse dynamics (``*.sto``: ``ankle_angle_r_moment`` in N·m) and ground
reaction forces (``*_grf.mot``, with the ExternalLoads ``.xml`` that says which plate acts on
which foot). The files are read by a small strict reader (``read_opensim``): no maintained
Python library reads these headers correctly (docs: trials). C3D files (``C3DTrial``: the lab
model's angle and moment points; heel strikes from its force plates, else its Foot Strike events,
else its hip and knee angles) are read with ezc3d.

Sign frame (docs: trials, the model): OpenSim's ankle coordinate is positive in dorsiflexion,
as the tool's θ; a generalized force has its coordinate's sign, so ``ankle_angle_r_moment`` is
dorsiflexor positive and the tool's CSV moment (plantarflexor positive) is its negative; the
actuator torque T on the foot (eq. 1) is then the ID moment itself.

Strides run from one heel strike of the chosen side to the next: on the vertical ground
reaction force (a rising crossing of ``threshold_N`` followed by at least ``min_stance_s`` of
contact) or, without force data, at the most anterior position of the ankle relative to the
hip (``kinematic_heel_strikes``). Partial and implausible strides are dropped, each with a line
saying why; each accepted stride is resampled to ``points`` samples from 0 % to 100 % of itself.
"""

from __future__ import annotations

import dataclasses
import fnmatch
import hashlib
import math
import xml.etree.ElementTree as ET
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ankle_jax.physics import gait as gait_mod
from ankle_jax.physics import gaitset as gaitset_mod
from ankle_jax.physics import model
from ankle_jax import quantities
from ankle_jax._precision import in_float64
from ankle_jax.errors import InputError
from ankle_jax.physics.gait import Gait

#: "both" pools the strides of the two legs (a symmetric gait: twice the strides).
SIDES = ("right", "left", "both")
#: Vertical force above which a foot is in contact, N (above the plates' noise, below any stance).
DEFAULT_THRESHOLD_N = 20.0
#: Shortest contact that counts as a stance, s (walking: 0.5-0.8 s; a bump or a tap is shorter).
DEFAULT_MIN_STANCE_S = 0.2
#: Samples per resampled stride, 0 % to 100 % inclusive (1 % steps, as gait labs report).
DEFAULT_POINTS = 101
#: A stride whose duration is more than this fraction from the median of its trials is implausible
#: (a missed contact off the plates makes a stride of two).
STRIDE_TIME_TOLERANCE = 0.25
#: Half-window of the kinematic method's maxima, s: one maximum per stride of at least twice this.
KINEMATIC_HALF_WINDOW_S = 0.3
#: Times of two files count as the same sample when they differ by less than this fraction of it.
ALIGN_TOLERANCE = 0.01
STRIDES_FORMAT = "# ankle-jax strides, format 1"
_SUFFIX = {"right": "r", "left": "l"}


def side_words(side: str) -> str:
    """'right', 'left', or 'right and left' (for 'both')."""
    return "right and left" if side == "both" else side


# --- reading OpenSim files ------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Table:
    """An OpenSim storage file: header ``key=value`` pairs, column labels, rows (first column time)."""

    name: str
    header: dict
    labels: tuple[str, ...]
    data: np.ndarray  # (rows, columns)

    @property
    def time(self) -> np.ndarray:
        return self.data[:, 0]

    def column(self, label: str, field: str) -> np.ndarray:
        """One column by label; a missing one names the columns present."""
        if label not in self.labels:
            raise InputError(field, f"{self.name}: no column {label!r} (columns: {', '.join(self.labels)})")
        v = self.data[:, self.labels.index(label)]
        if not np.all(np.isfinite(v)):
            raise InputError(field, f"{self.name}: column {label!r} has NaN or infinite values")
        return v


def read_opensim(path: str | Path, field: str) -> Table:
    """Read an OpenSim ``.mot`` / ``.sto`` file (the header up to ``endheader``, tab-separated labels,
    numeric rows); every departure is one line naming the file. ``nRows`` / ``nColumns``, where the
    header has them, must match the data (a truncated file)."""
    path = Path(path)
    name = path.name
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError(field, f"cannot read {path}: {e.strerror if isinstance(e, OSError) else e}") from None
    lines = text.splitlines()
    end = next((i for i, ln in enumerate(lines) if ln.strip().lower() == "endheader"), None)
    if end is None:
        raise InputError(field, f"{name}: no 'endheader' line: not an OpenSim .mot/.sto file")
    header = {}
    for ln in lines[:end]:
        if "=" in ln:
            k, _, v = ln.partition("=")
            header[k.strip()] = v.strip()
    body = [ln for ln in lines[end + 1:] if ln.strip()]
    if not body:
        raise InputError(field, f"{name}: no column labels after 'endheader'")
    labels = tuple(s.strip() for s in (body[0].split("\t") if "\t" in body[0] else body[0].split()))
    labels = tuple(s for s in labels if s) if "\t" in body[0] else labels
    if not labels or labels[0].lower() != "time":
        raise InputError(field, f"{name}: the first column must be 'time', got {labels[0] if labels else ''!r}")
    dup = next((h for i, h in enumerate(labels) if h in labels[:i]), None)
    if dup is not None:
        raise InputError(field, f"{name}: column {dup!r} appears twice")
    rows = []
    for i, ln in enumerate(body[1:], start=1):
        parts = ln.split()
        if len(parts) != len(labels):
            raise InputError(field, f"{name}: data row {i} has {len(parts)} fields, the labels {len(labels)}")
        try:
            rows.append([float(v) for v in parts])
        except ValueError:
            bad = next(j for j, v in enumerate(parts) if not _is_float(v))
            raise InputError(field, f"{name}: column {labels[bad]!r} row {i}: not a number: {parts[bad]!r}") from None
    for key, got in (("nRows", len(rows)), ("nColumns", len(labels))):
        if key in header:
            try:
                want = int(header[key])
            except ValueError:
                raise InputError(field, f"{name}: header {key}={header[key]!r} is not an integer") from None
            if want != got:
                raise InputError(field, f"{name}: header says {key}={want}, the file has {got} (truncated?)")
    data = np.asarray(rows, np.float64).reshape(len(rows), len(labels))
    if len(rows) < 2:
        raise InputError(field, f"{name}: {len(rows)} data rows")
    if np.any(np.diff(data[:, 0]) <= 0):
        raise InputError(field, f"{name}: time is not strictly increasing")
    return Table(name=name, header=header, labels=labels, data=data)


def _is_float(v: str) -> bool:
    try:
        float(v)
        return True
    except ValueError:
        return False


def _in_degrees(t: Table, angle: np.ndarray, label: str, field: str) -> np.ndarray:
    """The angle in degrees, from the header's ``inDegrees``, checked against the values' span."""
    flag = t.header.get("inDegrees", "").lower()
    if flag not in ("yes", "no"):
        raise InputError(field, f"{t.name}: the header has no inDegrees=yes|no line (units of {label!r} unknown)")
    lo, hi = gait_mod.PLAUSIBLE["angle_span_deg"]
    span = float(np.ptp(angle))
    if flag == "yes" and span < lo:
        raise InputError(field, f"{t.name}: header says inDegrees=yes but {label!r} spans {span:.3g}, less than "
                                f"{lo:g}° (radians?)")
    if flag == "no" and span > math.radians(hi):
        raise InputError(field, f"{t.name}: header says inDegrees=no but {label!r} spans {span:.3g} rad, more than "
                                f"{math.radians(hi):.3g} (degrees?)")
    return angle if flag == "yes" else np.rad2deg(angle)


def _rate(t: np.ndarray, name: str, field: str) -> float:
    """Sample spacing of a uniformly sampled file, s."""
    d = np.diff(t)
    dt = float(np.median(d))
    if np.max(np.abs(d - dt)) > 0.05 * dt:
        raise InputError(field, f"{name}: not uniformly sampled (spacing {d.min():.4g}-{d.max():.4g} s)")
    return dt


def _align(ik: Table, idt: Table) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time, IK rows, ID rows) on the samples both files hold; refuses what cannot be aligned."""
    dt_ik, dt_id = _rate(ik.time, ik.name, "trials.ik"), _rate(idt.time, idt.name, "trials.id")
    if abs(dt_ik - dt_id) > ALIGN_TOLERANCE * dt_ik:
        raise InputError("trials.id", f"{idt.name}: sampled at {1 / dt_id:.4g} Hz, {ik.name} at {1 / dt_ik:.4g} Hz: "
                                      "cannot be aligned (export both from the same motion)")
    shift = (idt.time[0] - ik.time[0]) / dt_ik
    k = round(shift)
    if abs(shift - k) > ALIGN_TOLERANCE:
        raise InputError("trials.id", f"{idt.name}: its samples lie {shift - k:+.2f} of a sample from {ik.name}'s: "
                                      "cannot be aligned")
    i0, j0 = max(k, 0), max(-k, 0)  # first common row in IK, in ID
    n = min(ik.data.shape[0] - i0, idt.data.shape[0] - j0)
    if n < 2:
        raise InputError("trials.id", f"{idt.name} ({idt.time[0]:.4g}-{idt.time[-1]:.4g} s) and {ik.name} "
                                      f"({ik.time[0]:.4g}-{ik.time[-1]:.4g} s) share no samples")
    return ik.time[i0:i0 + n], ik.data[i0:i0 + n], idt.data[j0:j0 + n]


# --- heel strikes ---------------------------------------------------------------------------


def force_heel_strikes(time, force, *, threshold_N: float = DEFAULT_THRESHOLD_N,
                       min_stance_s: float = DEFAULT_MIN_STANCE_S) -> np.ndarray:
    """Heel strikes, s: rising crossings of ``threshold_N`` by the vertical force (linearly
    interpolated between samples) after which the foot stays in contact at least ``min_stance_s``
    (or to the end of the file). A contact under way at the first sample has no heel strike in the file."""
    time, force = np.asarray(time, np.float64), np.asarray(force, np.float64)
    on = force > threshold_N
    rises = np.flatnonzero(~on[:-1] & on[1:]) + 1
    falls = np.flatnonzero(on[:-1] & ~on[1:]) + 1
    out = []
    for i in rises:
        f0, f1 = force[i - 1], force[i]
        t_hs = time[i - 1] + (threshold_N - f0) / (f1 - f0) * (time[i] - time[i - 1])
        later = falls[falls > i]
        if not later.size or time[later[0]] - t_hs >= min_stance_s:  # a contact still on at the end counts
            out.append(t_hs)
    return np.asarray(out, np.float64)


def kinematic_heel_strikes(time, pelvis_tilt_deg, hip_flexion_deg, knee_angle_deg,
                           *, half_window_s: float = KINEMATIC_HALF_WINDOW_S) -> np.ndarray:
    """Heel strikes from IK coordinates alone, s: the instants the ankle is most anterior relative to
    the hip (the heel-to-pelvis method of Zeni et al., Gait & Posture 27 (2008) 710-714, with the
    ankle joint for the heel marker).

    In the sagittal plane the ankle lies sin φ_t + sin(φ_t + κ) thigh lengths ahead of the hip
    (thigh and shank of equal length), φ_t = pelvis_tilt + hip_flexion (OpenSim: both about the
    ground's z axis), κ = knee_angle (negative in flexion). A heel strike is a sample that is the
    maximum within ±``half_window_s`` (not within that of the file's ends), refined by a parabola
    through it and its neighbours.
    """
    time = np.asarray(time, np.float64)
    thigh = np.deg2rad(np.asarray(pelvis_tilt_deg) + np.asarray(hip_flexion_deg))
    x = np.sin(thigh) + np.sin(thigh + np.deg2rad(np.asarray(knee_angle_deg)))
    dt = float(np.median(np.diff(time)))
    w = max(int(round(half_window_s / dt)), 1)
    out = []
    for i in range(w, x.size - w):
        seg = x[i - w:i + w + 1]
        if x[i] == seg.max() and np.argmax(seg) == w:
            a, b, c = x[i - 1], x[i], x[i + 1]
            den = a - 2 * b + c
            off = 0.5 * (a - c) / den if den < 0 else 0.0
            out.append(time[i] + off * dt)
    return np.asarray(out, np.float64)


def find_external_loads(grf: str | Path) -> Path | None:
    """The OpenSim ExternalLoads .xml beside a GRF file whose ``<datafile>`` names that file (OpenSim's own
    link between the two), or None; the first by name if several do."""
    grf = Path(grf)
    for xml in sorted(grf.parent.glob("*.xml")):
        try:
            root = ET.parse(xml).getroot()
        except (OSError, ET.ParseError):
            continue
        for loads in root.iter("ExternalLoads"):
            if Path((loads.findtext("datafile") or "").strip()).name == grf.name:
                return xml
    return None


def _plate_columns(loads: str | Path, side: str, grf: Table) -> list[str]:
    """Vertical-force columns of the plates an OpenSim ExternalLoads file applies to the side's foot."""
    loads = Path(loads)
    try:
        root = ET.parse(loads).getroot()
    except (OSError, ET.ParseError) as e:
        raise InputError("trials.loads", f"cannot read {loads}: {getattr(e, 'strerror', None) or e}") from None
    suffix = "_" + _SUFFIX[side]
    cols = []
    for ef in root.iter("ExternalForce"):
        body = (ef.findtext("applied_to_body") or "").strip()
        ident = (ef.findtext("force_identifier") or "").strip()
        if (ef.findtext("isDisabled") or "false").strip().lower() == "true" or not body.endswith(suffix):
            continue
        cols.append(ident + "y")  # OpenSim's ground frame: y is up
    if not cols:
        raise InputError("trials.loads", f"{loads.name}: no ExternalForce applied to a {side} body (*{suffix})")
    for c in cols:
        grf.column(c, "trials.grf")
    return cols


# --- one trial ------------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Trial:
    """One trial's files: IK (.mot), ID (.sto), and optionally GRF (.mot) with either the ExternalLoads
    ``loads`` (.xml, which plate acts on which foot) or ``vertical_force`` (the column(s) to sum);
    with neither, the ExternalLoads .xml beside the GRF file that names it (``find_external_loads``)."""

    ik: str | Path
    id: str | Path
    grf: str | Path | None = None
    loads: str | Path | None = None
    vertical_force: tuple[str, ...] = ()
    name: str | None = None

    @property
    def file(self) -> str:
        """The file whose name groups the trial (the IK file)."""
        return Path(self.ik).name

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        stem = Path(self.ik).stem
        for tail in ("_ik", "_IK", "_Ik"):
            stem = stem.removesuffix(tail)
        return stem


@dataclasses.dataclass(frozen=True)
class _Cut:
    label: str
    files: tuple[str, ...]
    method: str
    heel_strikes: np.ndarray
    strides: list  # (start, end, angle_deg (P,), moment_Nm (P,)) in the tool's frame
    dropped: list  # lines
    source: str = ""  # where the heel strikes come from: grf, force_plates, events, kinematic


def _interp(t_src: np.ndarray, y: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Catmull-Rom cubic interpolation of uniformly sampled ``y`` at ``t`` (inside the samples):
    C¹ and third-order accurate, so peaks between 60 Hz samples are not clipped as linear would."""
    dt = (t_src[-1] - t_src[0]) / (t_src.size - 1)
    u = (t - t_src[0]) / dt
    i = np.clip(np.floor(u).astype(int), 0, t_src.size - 2)
    s = u - i
    p = np.concatenate([[2 * y[0] - y[1]], y, [2 * y[-1] - y[-2]]])  # linear extension past the ends
    p0, p1, p2, p3 = p[i], p[i + 1], p[i + 2], p[i + 3]
    return 0.5 * (2 * p1 + (-p0 + p2) * s + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s * s
                  + (-p0 + 3 * p1 - 3 * p2 + p3) * s ** 3)


def _cut(trial: Trial, side: str, mass: float, threshold_N: float, min_stance_s: float, points: int) -> _Cut:
    s = _SUFFIX[side]
    ik, idt = read_opensim(trial.ik, "trials.ik"), read_opensim(trial.id, "trials.id")
    a_label, m_label = f"ankle_angle_{s}", f"ankle_angle_{s}_moment"
    angle_all = _in_degrees(ik, ik.column(a_label, "trials.ik"), a_label, "trials.ik")
    idt.column(m_label, "trials.id")
    t, ik_rows, id_rows = _align(ik, idt)
    angle = angle_all[np.searchsorted(ik.time, t[0]):][: t.size]
    moment = -id_rows[:, idt.labels.index(m_label)]  # OpenSim: dorsiflexor +; the tool's CSV: plantarflexor +
    files = (Path(trial.ik).name, Path(trial.id).name)
    if t[-1] - t[0] < gait_mod.PLAUSIBLE["stride_time_s"][0]:
        raise InputError("trials.ik", f"{ik.name}: IK/ID span {t[0]:.4g}-{t[-1]:.4g} s is shorter than one stride")
    if trial.grf is not None:
        grf = read_opensim(trial.grf, "trials.grf")
        if trial.loads is not None and trial.vertical_force:
            raise InputError("trials.vertical_force", "give either the ExternalLoads file or the force columns, not both")
        if trial.loads is not None:
            cols = _plate_columns(trial.loads, side, grf)
            files += (Path(trial.grf).name, Path(trial.loads).name)
        elif trial.vertical_force:
            cols = list(trial.vertical_force)
            files += (Path(trial.grf).name,)
        else:
            found = find_external_loads(trial.grf)
            if found is None:
                raise InputError("trials.loads", f"{grf.name}: which plate is the {side} foot's? No ExternalLoads .xml "
                                                 "beside it names it as its datafile; give one (--loads) or the "
                                                 "vertical force column (--vertical-force)")
            cols = _plate_columns(found, side, grf)
            files += (Path(trial.grf).name, found.name)
        fz = sum(grf.column(c, "trials.grf") for c in cols)
        if grf.time[-1] <= t[0] or grf.time[0] >= t[-1]:
            raise InputError("trials.grf", f"{grf.name} ({grf.time[0]:.4g}-{grf.time[-1]:.4g} s) does not overlap "
                                           f"{ik.name} ({t[0]:.4g}-{t[-1]:.4g} s)")
        hs = force_heel_strikes(grf.time, fz, threshold_N=threshold_N, min_stance_s=min_stance_s)
        method = f"vertical force of {' + '.join(cols)} > {threshold_N:g} N for >= {min_stance_s:g} s"
        where, source = grf.name, "grf"
    else:
        if trial.loads is not None or trial.vertical_force:
            raise InputError("trials.loads", "the plate mapping needs a GRF file (--grf)")
        tilt = ik.column("pelvis_tilt", "trials.ik") if "pelvis_tilt" in ik.labels else np.zeros(ik.time.size)
        hip = _in_degrees(ik, ik.column(f"hip_flexion_{s}", "trials.ik"), f"hip_flexion_{s}", "trials.ik")
        knee = _in_degrees(ik, ik.column(f"knee_angle_{s}", "trials.ik"), f"knee_angle_{s}", "trials.ik")
        tilt = np.rad2deg(tilt) if ik.header.get("inDegrees", "").lower() == "no" else tilt
        hs = kinematic_heel_strikes(ik.time, tilt, hip, knee)
        method = "kinematic (ankle most anterior to the hip)"
        where, source = ik.name, "kinematic"
    hs_field = "trials.grf" if trial.grf is not None else "trials.ik"
    strides, dropped = _strides(trial.label, side, hs, t, angle, moment, points, where=where, method=method,
                                hs_field=hs_field, span_where=ik.name, span="IK/ID")
    return _Cut(trial.label, files, method, hs, strides, dropped, source)


def _strides(label, side, hs, t, angle, moment, points, *, where, method, hs_field, span_where, span):
    """(strides, dropped) between consecutive heel strikes ``hs`` of signals sampled at ``t``."""
    if hs.size == 0:
        raise InputError(hs_field, f"{where}: no {side} heel strike found ({method})")
    if hs.size < 2:
        raise InputError(hs_field, f"{where}: one {side} heel strike ({hs[0]:.4g} s; {method}): a trial shorter "
                                   "than one stride")
    strides, dropped = [], []
    pct = np.linspace(0.0, 100.0, points)
    for a, b in zip(hs[:-1], hs[1:]):
        if a < t[0] or b > t[-1]:
            dropped.append(f"{label} {side} stride {a:.4g}-{b:.4g} s: partial ({span} span {t[0]:.4g}-{t[-1]:.4g} s)")
            continue
        tt = a + pct / 100.0 * (b - a)
        strides.append((a, b, _interp(t, angle, tt), _interp(t, moment, tt)))
    if not strides:
        raise InputError("trials.ik" if span == "IK/ID" else "trials.c3d",
                         f"{span_where}: no full {side} stride inside the {span} span {t[0]:.4g}-{t[-1]:.4g} s "
                         f"(heel strikes at {', '.join(f'{h:.4g}' for h in hs)} s)")
    return strides, dropped


# --- C3D ------------------------------------------------------------------------------------

#: A C3D point's units -> factor to N·m, and whether the values are per kg of body mass.
_MOMENT_UNITS = {"nmm": (1e-3, False), "nm": (1.0, False), "nmm/kg": (1e-3, True), "nm/kg": (1.0, True)}
MOMENT_POSITIVE = ("plantarflexor", "dorsiflexor")
#: What a force plate may be given to (``C3DTrial.plate_side``): a foot, or none (the plate is not used).
PLATE_SIDES = ("right", "left", "none")
#: A heel marker this far outside a plate's outline still counts as over it, m (the marker sits a few
#: cm behind and above the heel's point of contact).
PLATE_MARGIN_M = 0.05
#: The heel marker's position over a plate is its mean over this time after the plate's heel strike,
#: s (the loading response: the heel is planted).
PLATE_HEEL_WINDOW_S = 0.1
#: Analog channels of each FORCE_PLATFORM:TYPE ezc3d computes (C3D user guide), and which are vertical.
_PLATE_CHANNELS = {1: ("Fx", "Fy", "Fz", "Px", "Py", "Tz"), 2: ("Fx", "Fy", "Fz", "Mx", "My", "Mz"),
                   3: ("Fx12", "Fx34", "Fy14", "Fy23", "Fz1", "Fz2", "Fz3", "Fz4"),
                   4: ("Fx", "Fy", "Fz", "Mx", "My", "Mz")}
_LENGTH_M = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


@dataclasses.dataclass(frozen=True)
class C3DTrial:
    """A trial in a C3D file with the lab model's ankle angle and moment as points (read by ezc3d).

    Defaults are Vicon Plug-in Gait's: ``<S>AnkleAngles`` and ``<S>AnkleMoment`` (S = R or L), the
    sagittal component first (X). ``angle_label`` / ``moment_label`` name other points (a ``{S}``
    in them is replaced by R or L). Angle units from ``POINT:ANGLE_UNITS`` (deg or rad); moment
    units from ``moment_units`` or else ``POINT:MOMENT_UNITS`` (Nmm, Nm, Nmm/kg, Nm/kg).
    ``moment_positive``: which moment the model writes as positive (default plantarflexor; check it
    against the lab's own report); a mean stride whose largest moment is then a dorsiflexor one is
    refused as a sign error.

    Heel strikes, in this order of preference (docs: trials): the force plates (``FORCE_PLATFORM``,
    the vertical force through ``force_heel_strikes``) where they give two or more of the side's;
    else the file's ``Foot Strike`` events; else ``kinematic_heel_strikes`` on the points
    ``hip_label``, ``knee_label`` and (optional) ``pelvis_label``. A plate's contact belongs to the
    foot whose heel marker (``heel_label``) is over the plate, unless ``plate_side`` gives every
    plate's foot ("1=right,2=left", or a mapping plate number -> right / left / none).
    """

    c3d: str | Path
    angle_label: str = "{S}AnkleAngles"
    moment_label: str = "{S}AnkleMoment"
    moment_units: str | None = None
    moment_positive: str = "plantarflexor"
    name: str | None = None
    plate_side: str | None = None
    heel_label: str = "{S}HEE"
    hip_label: str = "{S}HipAngles"
    knee_label: str = "{S}KneeAngles"
    pelvis_label: str = "{S}PelvisAngles"

    @property
    def file(self) -> str:
        return Path(self.c3d).name

    @property
    def label(self) -> str:
        return self.name or Path(self.c3d).stem


def parse_plate_side(value, field: str = "trials.plate_side") -> dict[int, str]:
    """Plate number (1-based, as the lab software numbers them) -> 'right' / 'left' / 'none', from
    "1=right,2=left" or a mapping; {} for None."""
    if value is None:
        return {}
    if isinstance(value, str):
        pairs = []
        for part in value.replace(";", ",").split(","):
            k, eq, v = part.partition("=")
            if not eq:
                raise InputError(field, f"expected PLATE=SIDE pairs like 1=right,2=left, got {value!r}")
            pairs.append((k.strip(), v.strip()))
    elif isinstance(value, dict):
        pairs = list(value.items())
    else:
        raise InputError(field, f"expected PLATE=SIDE pairs like 1=right,2=left, got {value!r}")
    out: dict[int, str] = {}
    for k, v in pairs:
        try:
            n = int(k)
        except (TypeError, ValueError):
            n = 0
        if isinstance(k, bool) or n < 1:
            raise InputError(field, f"plate numbers start at 1, got {k!r}")
        if v not in PLATE_SIDES:
            raise InputError(field, f"plate {n}: one of {', '.join(PLATE_SIDES)}, got {v!r}")
        if n in out:
            raise InputError(field, f"plate {n} given twice")
        out[n] = v
    return out


def _c3d_read(path: Path, plates: bool = False):
    try:
        import ezc3d
    except ImportError:
        raise InputError("trials.c3d", "reading C3D needs ezc3d: pip install 'ankle-jax[trials]'") from None
    if not path.is_file():
        raise InputError("trials.c3d", f"cannot read {path}: no such file")
    try:
        return ezc3d.c3d(str(path), extract_forceplat_data=plates)
    except Exception as e:  # ezc3d raises plain RuntimeErrors on a damaged or non-C3D file
        what = "ezc3d cannot compute its force plates" if plates else "not a readable C3D file"
        raise InputError("trials.c3d", f"{path.name}: {what} ({e})") from None


def _c3d_param(c, group: str, key: str, default=None):
    try:
        return c["parameters"][group][key]["value"]
    except KeyError:
        return default


@dataclasses.dataclass(frozen=True)
class _Plate:
    """One force plate of a C3D: number (1-based), vertical force (N, stance positive) at ``time``
    (s), and its outline: centre, unit axes ex, ey and half-sizes, in the points' units."""

    number: int
    time: np.ndarray
    vertical: np.ndarray
    centre: np.ndarray
    ex: np.ndarray
    ey: np.ndarray
    half: tuple[float, float]


def _c3d_plates(c, path: Path) -> list[_Plate]:
    """The C3D's force plates (``FORCE_PLATFORM:USED`` of them), their parameters checked first (one
    line naming the plate and the parameter), then computed by ezc3d (analogs with ``ANALOG:OFFSET``,
    ``SCALE`` and ``GEN_SCALE`` applied, TYPE 4's ``CAL_MATRIX``; the force in the lab frame). The
    vertical force is the component along the plate's normal (from its CORNERS: the lab's vertical,
    whichever axis is up), with the sign that makes a stance positive (labs store either the force
    on the plate or the reaction)."""
    name = path.name
    used = _c3d_param(c, "FORCE_PLATFORM", "USED")
    n = int(np.ravel(used)[0]) if used is not None and np.size(used) else 0
    if n <= 0:
        return []

    def bad(msg):
        raise InputError("trials.c3d", f"{name}: {msg}")

    point_rate = float(np.ravel(_c3d_param(c, "POINT", "RATE", [0.0]))[0] or c["header"]["points"]["frame_rate"])
    analog_rate = float(np.ravel(_c3d_param(c, "ANALOG", "RATE", [0.0]))[0])
    ratio = analog_rate / point_rate if point_rate > 0 else math.nan
    if not (ratio >= 1 and abs(ratio - round(ratio)) <= 1e-6 * ratio):
        bad(f"force plates sampled at ANALOG:RATE {analog_rate:g} Hz, not a whole multiple of POINT:RATE "
            f"{point_rate:g} Hz: their samples cannot be placed in time")
    if abs(float(c["header"]["analogs"]["frame_rate"]) - analog_rate) > 1e-6 * analog_rate:
        bad(f"ANALOG:RATE {analog_rate:g} Hz but the header holds {c['header']['analogs']['frame_rate']:g} Hz "
            "of analog samples")
    n_analog = int(np.ravel(_c3d_param(c, "ANALOG", "USED", [0]))[0])
    types = np.ravel(_c3d_param(c, "FORCE_PLATFORM", "TYPE", []))
    channel = np.asarray(_c3d_param(c, "FORCE_PLATFORM", "CHANNEL", np.zeros((0, 0))))
    channel = channel.reshape(channel.shape[0], -1) if channel.ndim >= 1 and channel.size else np.zeros((0, 0))
    corners = np.ravel(_c3d_param(c, "FORCE_PLATFORM", "CORNERS", []), order="F")
    origin = np.ravel(_c3d_param(c, "FORCE_PLATFORM", "ORIGIN", []), order="F")
    cal = np.asarray(_c3d_param(c, "FORCE_PLATFORM", "CAL_MATRIX", np.zeros(0)))
    offset = np.ravel(_c3d_param(c, "ANALOG", "OFFSET", []))
    for p in range(n):
        k = p + 1
        if types.size <= p:
            bad(f"FORCE_PLATFORM:USED is {n} but TYPE gives {types.size} plate(s)")
        t = int(types[p])
        if t not in _PLATE_CHANNELS:
            bad(f"force plate {k}: FORCE_PLATFORM:TYPE {t} is not one ezc3d computes (1-4)")
        chans = _PLATE_CHANNELS[t]
        vertical = [i for i, ch in enumerate(chans) if ch.startswith("Fz")]
        if channel.shape[1] <= p or channel.shape[0] <= max(vertical):
            bad(f"force plate {k}: no vertical force channel (FORCE_PLATFORM:CHANNEL has no {chans[vertical[0]]} "
                f"row for it; TYPE {t} needs {', '.join(chans)})")
        for i, ch in enumerate(chans):
            a = int(channel[i, p]) if i < channel.shape[0] else 0
            if not 1 <= a <= n_analog:
                what = "no vertical force channel: " if i in vertical else ""
                bad(f"force plate {k}: {what}FORCE_PLATFORM:CHANNEL gives {ch} as analog channel {a}, "
                    f"not one of the file's {n_analog}")
        neg = [int(channel[i, p]) for i in range(len(chans)) if offset.size >= channel[i, p] and
               offset[int(channel[i, p]) - 1] < 0]
        if neg:  # ezc3d 1.7 subtracts |OFFSET|, the C3D format says OFFSET
            bad(f"force plate {k}: analog channel {neg[0]} has a negative ANALOG:OFFSET "
                f"({int(offset[neg[0] - 1])}), which ezc3d reads as positive")
        if corners.size < 12 * (p + 1) or origin.size < 3 * (p + 1):
            bad(f"force plate {k}: FORCE_PLATFORM:CORNERS or ORIGIN has no entry for it")
        if t == 4 and (cal.ndim < 3 or cal.shape[:2] != (6, 6) or cal.shape[2] <= p):
            bad(f"force plate {k}: TYPE 4 needs a 6 x 6 FORCE_PLATFORM:CAL_MATRIX, the file has "
                f"{' x '.join(map(str, cal.shape)) or 'none'}")
    pf = _c3d_read(path, plates=True)["data"]["platform"]
    first = int(c["header"]["points"]["first_frame"])
    out = []
    for p in range(n):
        cn = corners[12 * p:12 * (p + 1)].reshape(4, 3)  # corner i = (x, y, z)
        ax, ay = cn[0] - cn[1], cn[0] - cn[3]  # the plate's axes, as ezc3d builds its frame
        normal = np.cross(ax, ay)
        if not np.linalg.norm(normal) > 0:
            bad(f"force plate {p + 1}: FORCE_PLATFORM:CORNERS do not span a plate")
        force = np.asarray(pf[p]["force"], np.float64)  # (3, samples), lab frame
        v = (normal / np.linalg.norm(normal)) @ force
        if not np.all(np.isfinite(v)):
            bad(f"force plate {p + 1}: the vertical force has NaN or infinite samples")
        v = -v if -v.min() > v.max() else v
        time = (first + np.arange(v.size) / round(ratio)) / point_rate
        out.append(_Plate(p + 1, time, v, cn.mean(axis=0), ax / np.linalg.norm(ax), ay / np.linalg.norm(ay),
                          (np.linalg.norm(ax) / 2, np.linalg.norm(ay) / 2)))
    return out


def _merge_strikes(hs: Sequence[float], min_stance_s: float) -> np.ndarray:
    """Heel strikes of one foot in time order, one per stance: a foot landing across two plates gives
    one crossing on each; the earliest is kept."""
    out: list[float] = []
    for h in sorted(hs):
        if not out or h - out[-1] >= min_stance_s:
            out.append(h)
    return np.asarray(out, np.float64)


def _plate_heel_strikes(c, path: Path, trial: C3DTrial, side: str, labels: list[str], t: np.ndarray,
                        threshold_N: float, min_stance_s: float) -> tuple[np.ndarray, str] | None:
    """The side's heel strikes on the force plates (``force_heel_strikes`` on each plate's vertical
    force) and their method line, or None where the file has no plates. Each contact goes to the
    foot ``trial.plate_side`` gives its plate or else to the foot whose heel marker is over the plate
    (its mean over ``PLATE_HEEL_WINDOW_S`` after the strike, within ``PLATE_MARGIN_M`` of the
    outline); a contact that neither or both heel markers are over is refused, as is a plate with
    contacts and no side."""
    name = path.name
    plates = _c3d_plates(c, path)
    given = parse_plate_side(trial.plate_side)
    if not plates:
        if given:
            raise InputError("trials.plate_side", f"{name}: the file has no force plates (FORCE_PLATFORM:USED)")
        return None
    unknown = sorted(set(given) - {pl.number for pl in plates})
    if unknown:
        raise InputError("trials.plate_side", f"{name}: no force plate {unknown[0]} (the file has "
                                              f"{len(plates)})")
    units = str((_c3d_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]).strip().lower()
    if not given and units not in _LENGTH_M:
        raise InputError("trials.c3d", f"{name}: POINT:UNITS {units!r}, expected mm, cm or m")
    pts = None
    heels = {}
    mine, used = [], []
    for pl in plates:
        hs = force_heel_strikes(pl.time, pl.vertical, threshold_N=threshold_N, min_stance_s=min_stance_s)
        if not hs.size:
            continue
        if given:
            if pl.number not in given:
                raise InputError("trials.plate_side", f"{name}: force plate {pl.number} has contacts (first at "
                                                      f"{hs[0]:.4g} s) but no side given: right, left or none")
            if given[pl.number] == side:
                mine += list(hs)
                used.append(pl.number)
            continue
        if pts is None:
            pts = np.asarray(c["data"]["points"], np.float64)
            for leg in ("right", "left"):
                lab = trial.heel_label.replace("{S}", _SUFFIX[leg].upper())
                if lab not in labels:
                    raise InputError("trials.plate_side", f"{name}: which foot is on force plate {pl.number} "
                                                          f"(contact at {hs[0]:.4g} s)? No heel marker {lab!r} to "
                                                          "tell: give the plates' feet (--c3d-plate-side "
                                                          "1=right,2=left)")
                heels[leg] = pts[:3, labels.index(lab)]
        margin = PLATE_MARGIN_M / _LENGTH_M[units]
        for h in hs:
            win = (t >= h) & (t <= h + PLATE_HEEL_WINDOW_S)
            win = win if win.any() else np.abs(t - h) == np.abs(t - h).min()
            over = []
            for leg, xyz in heels.items():
                at = xyz[:, win]
                if np.all(np.isnan(at)):
                    continue
                d = np.nanmean(at, axis=1) - pl.centre
                if abs(d @ pl.ex) <= pl.half[0] + margin and abs(d @ pl.ey) <= pl.half[1] + margin:
                    over.append(leg)
            if len(over) != 1:
                who = "both heel markers are" if over else "neither heel marker is"
                raise InputError("trials.plate_side", f"{name}: force plate {pl.number}'s contact at {h:.4g} s: "
                                                      f"{who} over the plate: give the plates' feet "
                                                      "(--c3d-plate-side 1=right,2=left)")
            if over[0] == side:
                mine.append(h)
                if pl.number not in used:
                    used.append(pl.number)
    rule = "as given" if given else "by the heel marker over it"
    plate_words = f"force plate{'s' if len(used) > 1 else ''} {', '.join(map(str, used))}" if used else "force plates"
    method = (f"{plate_words} ({side} foot {rule}): vertical force > {threshold_N:g} N for >= {min_stance_s:g} s")
    return _merge_strikes(mine, min_stance_s), method


def _c3d_sagittal(c, labels, label, a_units, name):
    """A point's X component (the lab model's sagittal angle), degrees."""
    x = np.asarray(c["data"]["points"], np.float64)[0, labels.index(label)]
    if not np.all(np.isfinite(x)):
        raise InputError("trials.c3d", f"{name}: {label} has gaps (NaN); fill them in the lab software")
    return np.rad2deg(x) if a_units.startswith("rad") else x


def _cut_c3d(trial: C3DTrial, side: str, mass: float, threshold_N: float, min_stance_s: float, points: int) -> _Cut:
    path = Path(trial.c3d)
    name = path.name
    if trial.moment_positive not in MOMENT_POSITIVE:
        raise InputError("trials.moment_positive", f"one of {', '.join(MOMENT_POSITIVE)}, got {trial.moment_positive!r}")
    c = _c3d_read(path)
    labels = [str(x).strip() for x in _c3d_param(c, "POINT", "LABELS", [])]
    S = _SUFFIX[side].upper()
    a_label, m_label = trial.angle_label.replace("{S}", S), trial.moment_label.replace("{S}", S)
    for lab in (a_label, m_label):
        if lab not in labels:
            raise InputError("trials.c3d", f"{name}: no point {lab!r} (points: {', '.join(labels) or 'none'})")
    pts = np.asarray(c["data"]["points"], np.float64)
    angle = pts[0, labels.index(a_label)]
    moment = pts[0, labels.index(m_label)]
    if not (np.all(np.isfinite(angle)) and np.all(np.isfinite(moment))):
        raise InputError("trials.c3d", f"{name}: {a_label} or {m_label} has gaps (NaN); fill them in the lab software")
    rate = float(c["header"]["points"]["frame_rate"])
    t = (int(c["header"]["points"]["first_frame"]) + np.arange(angle.size)) / rate
    a_units = str((_c3d_param(c, "POINT", "ANGLE_UNITS", ["deg"]) or ["deg"])[0]).strip().lower()
    lo, hi = gait_mod.PLAUSIBLE["angle_span_deg"]
    if a_units.startswith("rad"):
        angle = np.rad2deg(angle)
    elif not a_units.startswith("deg"):
        raise InputError("trials.c3d", f"{name}: POINT:ANGLE_UNITS {a_units!r}, expected deg or rad")
    if np.ptp(angle) < lo:
        raise InputError("trials.c3d", f"{name}: {a_label} spans {np.ptp(angle):.3g}° with ANGLE_UNITS {a_units!r}, "
                                       f"less than {lo:g}° (radians?)")
    units = (trial.moment_units or str((_c3d_param(c, "POINT", "MOMENT_UNITS", [""]) or [""])[0])).strip()
    key = units.lower().replace(".", "").replace("·", "").replace(" ", "")
    if key not in _MOMENT_UNITS:
        raise InputError("trials.moment_units", f"{name}: moment units {units!r} unknown: give one of Nmm, Nm, "
                                                "Nmm/kg, Nm/kg")
    factor, per_kg = _MOMENT_UNITS[key]
    moment = moment * factor * (mass if per_kg else 1.0)
    if trial.moment_positive == "dorsiflexor":
        moment = -moment

    # Heel strikes: the plates, else the events, else the kinematics (the first with a stride's two).
    trail = []  # in order of preference: (source, heel strikes, method), or a line on a missing one
    plates = _plate_heel_strikes(c, path, trial, side, labels, t, threshold_N, min_stance_s)
    trail.append("no force plates" if plates is None else ("force_plates", *plates))

    def enough():
        return any(not isinstance(x, str) and x[1].size >= 2 for x in trail)

    if not enough():
        ev_labels = [str(x).strip().lower() for x in _c3d_param(c, "EVENT", "LABELS", [])]
        ev_ctx = [str(x).strip().lower() for x in _c3d_param(c, "EVENT", "CONTEXTS", [])]
        times = np.asarray(_c3d_param(c, "EVENT", "TIMES", np.zeros((2, 0))), np.float64).reshape(2, -1)
        ev = np.sort([60.0 * times[0, i] + times[1, i] for i in range(min(len(ev_labels), len(ev_ctx),
                                                                          times.shape[1]))
                      if ev_labels[i] == "foot strike" and ev_ctx[i] == side])
        trail.append(("events", np.asarray(ev, np.float64), f"the C3D's {side.capitalize()} Foot Strike events"))
    if not enough():
        kin = [trial.hip_label.replace("{S}", S), trial.knee_label.replace("{S}", S)]
        missing = [lab for lab in kin if lab not in labels]
        if missing:
            trail.append(f"no point {missing[0]!r} for the kinematic method")
        else:
            pelvis = trial.pelvis_label.replace("{S}", S)
            tilt = _c3d_sagittal(c, labels, pelvis, a_units, name) if pelvis in labels else np.zeros(t.size)
            hip, knee = (_c3d_sagittal(c, labels, lab, a_units, name) for lab in kin)
            # Plug-in Gait: pelvic tilt anterior +, hip flexion (on the pelvis) +, knee flexion +; the
            # method's frame (OpenSim's): the thigh's angle = -tilt + hip, the knee negative in flexion.
            hs = kinematic_heel_strikes(t, -tilt, hip, -knee)
            trail.append(("kinematic", hs, f"kinematic (ankle most anterior to the hip: {', '.join(kin)}"
                                           f"{', ' + pelvis if pelvis in labels else ''})"))
    found = [x for x in trail if not isinstance(x, str)]
    pick = next((f for f in found if f[1].size >= 2), None) or next((f for f in found if f[1].size), None)
    notes = []
    for x in trail:
        if isinstance(x, str):
            notes.append(x)
        elif x is not pick:
            n = x[1].size
            notes.append(f"{x[2]}: {n if n else 'no'} {side} heel strike{'s' if n > 1 else ''}")
    if pick is None:
        raise InputError("trials.c3d", f"{name}: no {side} heel strike found ({'; '.join(notes)})")
    source, hs, method = pick
    method = method + (f" ({'; '.join(notes)})" if notes and source != "force_plates" else "")
    strides, dropped = _strides(trial.label, side, hs, t, angle, moment, points, where=name,
                                method=method, hs_field="trials.c3d", span_where=name, span="C3D")
    mean = np.mean([m for *_, m in strides], axis=0)
    if -mean.min() > mean.max():  # walking: the plantarflexor push-off dominates the stride's moment
        other = MOMENT_POSITIVE[1 - MOMENT_POSITIVE.index(trial.moment_positive)]
        raise InputError("trials.moment_positive", f"{name}: read as {trial.moment_positive} positive, {m_label}'s "
                                                   f"largest moment is a dorsiflexor one ({-mean.min() / mass:.3g} "
                                                   f"N·m/kg): is the model's moment {other} positive?")
    return _Cut(trial.label, (name,), method, hs, strides, dropped, source)


def _implausible(st: float, median: float, angle: np.ndarray, moment: np.ndarray, mass: float) -> str | None:
    lo, hi = gait_mod.PLAUSIBLE["stride_time_s"]
    if not lo <= st <= hi:
        return f"stride time {st:.3g} s outside {lo:g}-{hi:g} s"
    if abs(st - median) > STRIDE_TIME_TOLERANCE * median:
        return (f"stride time {st:.3g} s more than {STRIDE_TIME_TOLERANCE:.0%} from the median {median:.3g} s "
                "(a missed or extra heel strike?)")
    lo, hi = gait_mod.PLAUSIBLE["angle_span_deg"]
    if not lo <= np.ptp(angle) <= hi:
        return f"ankle angle spans {np.ptp(angle):.3g}°, outside {lo:g}-{hi:g}°"
    lo, hi = gait_mod.PLAUSIBLE["moment_per_kg"]
    peak = float(np.max(np.abs(moment))) / mass
    if not lo <= peak <= hi:
        return f"peak moment {peak:.3g} N·m/kg outside {lo:g}-{hi:g} N·m/kg"
    return None


# --- the strides of one or more trials ------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class Strides:
    """Accepted strides of one side, resampled to ``percent`` (0-100 %, inclusive).

    angle_deg: (S, P) dorsiflexion positive; moment_Nm: (S, P) plantarflexor positive (the tool's
    CSV frame: minus OpenSim's ``ankle_angle_<s>_moment``); duration_s, start_s: (S,); trial: the
    trial of each stride; dropped: one line per stride left out and why.
    """

    percent: np.ndarray
    angle_deg: np.ndarray
    moment_Nm: np.ndarray
    duration_s: np.ndarray
    start_s: np.ndarray
    trial: tuple[str, ...]
    side: str
    mass: float
    files: tuple[str, ...] = ()
    methods: tuple[str, ...] = ()
    dropped: tuple[str, ...] = ()
    heel_strikes: dict = dataclasses.field(default_factory=dict)
    #: trial label -> (source, method): where each trial's heel strikes come from (grf, force_plates,
    #: events, kinematic) and the method line.
    heel_strike_sources: dict = dataclasses.field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.duration_s.size)

    @property
    def stride_time(self) -> float:
        """Mean stride time, s."""
        return float(np.mean(self.duration_s))

    @property
    def mean_angle_deg(self) -> np.ndarray:
        return self.angle_deg.mean(axis=0)

    @property
    def mean_moment_Nm(self) -> np.ndarray:
        return self.moment_Nm.mean(axis=0)

    def _sd(self, x: np.ndarray) -> np.ndarray:
        return x.std(axis=0, ddof=1) if len(self) > 1 else np.zeros(x.shape[1])

    @property
    def sd_angle_deg(self) -> np.ndarray:
        """±1 SD across strides per sample (sample SD; 0 for one stride)."""
        return self._sd(self.angle_deg)

    @property
    def sd_moment_Nm(self) -> np.ndarray:
        return self._sd(self.moment_Nm)

    def select(self, keep: Sequence[bool]) -> "Strides":
        keep = np.asarray(keep, bool)
        return dataclasses.replace(self, angle_deg=self.angle_deg[keep], moment_Nm=self.moment_Nm[keep],
                                   duration_s=self.duration_s[keep], start_s=self.start_s[keep],
                                   trial=tuple(t for t, k in zip(self.trial, keep) if k))

    def mean_csv(self) -> str:
        """The mean stride in the tool's gait CSV (docs: gait data) with ±1 SD columns."""
        T = self.stride_time
        sd_t = float(np.std(self.duration_s, ddof=1)) if len(self) > 1 else 0.0
        head = [
            f"# Mean {side_words(self.side)} stride of {len(self)} stride(s) ({', '.join(sorted(set(self.trial)))}), "
            f"imported by ankle-jax from {', '.join(self.files)}.",
            f"# Heel strikes: {'; '.join(sorted(set(self.methods)))}.",
            f"# Body mass {self.mass:g} kg: load with --mass {self.mass:g} (aj.load_gait(path, mass={self.mass:g})). "
            f"Stride time {T:.4f} s (SD {sd_t:.4f} s).",
            "# ankle_angle_deg: dorsiflexion positive (OpenSim's ankle angle). ankle_moment_Nm_per_kg: "
            "plantarflexor positive (minus OpenSim's ankle moment, / mass).",
            "# *_sd_*: one standard deviation across the strides at each sample.",
            "time_s,percent_gait,ankle_angle_deg,ankle_moment_Nm_per_kg,ankle_angle_sd_deg,ankle_moment_sd_Nm_per_kg",
        ]
        rows = np.stack([self.percent / 100.0 * T, self.percent, self.mean_angle_deg, self.mean_moment_Nm / self.mass,
                         self.sd_angle_deg, self.sd_moment_Nm / self.mass], axis=1)
        return "\n".join(head + [",".join(f"{v:.8g}" for v in r) for r in rows]) + "\n"

    def strides_csv(self) -> str:
        """Every accepted stride (the strides file, format 1; ``load_strides`` reads it)."""
        head = [STRIDES_FORMAT, f"# mass_kg = {self.mass:.10g}", f"# side = {self.side}"]
        head += [f"# stride {k} = {tr} {a:.6f} {a + d:.6f}"
                 for k, (tr, a, d) in enumerate(zip(self.trial, self.start_s, self.duration_s))]
        head.append("stride,time_s,percent_gait,ankle_angle_deg,ankle_moment_Nm_per_kg")
        rows = []
        for k in range(len(self)):
            for p, a, m in zip(self.percent, self.angle_deg[k], self.moment_Nm[k]):
                rows.append(f"{k},{p / 100.0 * self.duration_s[k]:.8g},{p:.6g},{a:.8g},{m / self.mass:.8g}")
        return "\n".join(head + rows) + "\n"

    @in_float64
    def mean_gait(self, *, harmonics: int = gait_mod.DEFAULT_HARMONICS, samples: int = gait_mod.DEFAULT_SAMPLES,
                  name: str = "mean stride") -> Gait:
        """The mean stride as a ``Gait`` (the fit of ``gait.from_columns``)."""
        return gait_mod.from_columns(self.percent / 100.0 * self.stride_time, self.mean_angle_deg,
                                     self.mean_moment_Nm, name=name, mass=self.mass, harmonics=harmonics,
                                     samples=samples)

    @in_float64
    def gaits(self, *, harmonics: int = gait_mod.DEFAULT_HARMONICS, samples: int = gait_mod.DEFAULT_SAMPLES,
              name: str = "strides", sha256: str = "", force: bool = False) -> Gait:
        """Every stride as one ``Gait`` with a leading stride axis: angle, torque (S, 4, N), dt (S,);
        each fitted as ``gait.from_columns`` does (``force`` accepts strides outside its plausible ranges)."""
        gs = self._fits(harmonics, samples, name, force)
        return Gait(angle=np.stack([np.asarray(g.angle) for g in gs]), torque=np.stack([np.asarray(g.torque) for g in gs]),
                    dt=np.array([float(g.dt) for g in gs]), source=name, sha256=sha256, mass=self.mass,
                    harmonics=harmonics)


    def as_set(self, *, harmonics: int = gait_mod.DEFAULT_HARMONICS, samples: int = gait_mod.DEFAULT_SAMPLES,
               name: str = "strides", sha256: str = "", force: bool = False,
               strides_per_day: float = gaitset_mod.STRIDES_PER_DAY) -> gaitset_mod.GaitSet:
        """Every stride as one condition of a gait set (``stride_1`` ...), each of weight
        ``strides_per_day``/S: a day of this walking, its strides shared equally among the S measured
        ones, so the set's weighted energy is ``strides_per_day`` times the mean energy per stride
        (J per day, as every set's), and a design feasible for the set is feasible in every stride
        (the worst stride)."""
        conds = tuple(gaitset_mod.Condition(gait=g, name=f"stride_{k + 1}", weight=strides_per_day / len(self))
                      for k, g in enumerate(self._fits(harmonics, samples, name, force)))
        return gaitset_mod.GaitSet(conds, source=name, sha256=sha256, description=f"{len(self)} strides of {name}")

    @in_float64
    def _fits(self, harmonics, samples, name, force) -> list[Gait]:
        """Each stride fitted as ``gait.from_columns`` fits a gait CSV."""
        return [gait_mod.from_columns(self.percent / 100.0 * d, a, m, name=f"{name} stride {k}", mass=self.mass,
                                      harmonics=harmonics, samples=samples, force=force)
                for k, (d, a, m) in enumerate(zip(self.duration_s, self.angle_deg, self.moment_Nm))]


def import_trials(
    trials: Trial | C3DTrial | Sequence[Trial | C3DTrial],
    *,
    side: str,
    mass: float,
    threshold_N: float = DEFAULT_THRESHOLD_N,
    min_stance_s: float = DEFAULT_MIN_STANCE_S,
    points: int = DEFAULT_POINTS,
) -> Strides:
    """Read one or more trials (``Trial``: OpenSim IK + ID, optionally GRF; ``C3DTrial``: a C3D with the
    lab model's angle and moment, and force plates, Foot Strike events or hip and knee angles) and
    return the accepted strides of ``side`` ('right', 'left', or 'both': the two legs' strides
    pooled, each labelled ``trial:leg``) for a body of ``mass`` kg.

    Heel strikes come from the vertical force (``threshold_N``, ``min_stance_s``) where a trial has
    a GRF file, else from the kinematics (``kinematic_heel_strikes``); a C3D trial's from its force
    plates (the same detector and options), else its Foot Strike events, else its kinematics
    (``Strides.heel_strike_sources`` says which, per trial). A stride is dropped (a line
    in ``Strides.dropped``) when it is partial (outside the IK/ID span) or implausible: a stride
    time outside ``gait.PLAUSIBLE`` or more than ``STRIDE_TIME_TOLERANCE`` from the median of all
    the trials' strides, an angle span or peak moment per kg outside ``gait.PLAUSIBLE``.
    """
    if side not in SIDES:
        raise InputError("trials.side", f"one of {', '.join(SIDES)}, got {side!r}")
    if isinstance(mass, bool) or not isinstance(mass, (int, float)) or not (math.isfinite(mass) and mass > 0):
        raise InputError("trials.mass", f"must be a body mass > 0 kg, got {mass!r}")
    for field, v in (("trials.threshold_N", threshold_N), ("trials.min_stance_s", min_stance_s)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            raise InputError(field, f"must be a number > 0, got {v!r}")
    if isinstance(points, bool) or not isinstance(points, int) or not 21 <= points <= 10_001:
        raise InputError("trials.points", f"must be an integer in 21..10001, got {points!r}")
    trials = [trials] if isinstance(trials, (Trial, C3DTrial)) else list(trials)
    if not trials:
        raise InputError("trials", "no trial given")
    labels = [t.label for t in trials]
    dup = next((x for i, x in enumerate(labels) if x in labels[:i]), None)
    if dup is not None:
        raise InputError("trials", f"two trials named {dup!r} (their IK files' names)")
    legs = ("right", "left") if side == "both" else (side,)
    cuts = [_cut_c3d(t, leg, float(mass), threshold_N, min_stance_s, points) if isinstance(t, C3DTrial) else
            _cut(t, leg, float(mass), threshold_N, min_stance_s, points) for t in trials for leg in legs]
    if side == "both":
        cuts = [dataclasses.replace(c, label=f"{c.label}:{leg}") for c, leg in zip(cuts, legs * len(trials))]
    rows = [(c.label, a, b, ang, mom) for c in cuts for a, b, ang, mom in c.strides]
    median = float(np.median([b - a for _, a, b, _, _ in rows]))
    dropped = [line for c in cuts for line in c.dropped]
    keep = []
    for label, a, b, ang, mom in rows:
        why = _implausible(b - a, median, ang, mom, float(mass))
        if why is None:
            keep.append((label, a, b, ang, mom))
        else:
            dropped.append(f"{label} {side} stride {a:.4g}-{b:.4g} s: implausible: {why}")
    if not keep:
        raise InputError("trials", f"no plausible {side} stride in {', '.join(labels)}: " + "; ".join(dropped))
    return Strides(
        percent=np.linspace(0.0, 100.0, points),
        angle_deg=np.stack([k[3] for k in keep]), moment_Nm=np.stack([k[4] for k in keep]),
        duration_s=np.array([k[2] - k[1] for k in keep]), start_s=np.array([k[1] for k in keep]),
        trial=tuple(k[0] for k in keep), side=side, mass=float(mass),
        files=tuple(f for c in cuts for f in c.files), methods=tuple(c.method for c in cuts), dropped=tuple(dropped),
        heel_strikes={c.label: c.heel_strikes for c in cuts},
        heel_strike_sources={c.label: (c.source, c.method) for c in cuts},
    )


# --- the strides file -----------------------------------------------------------------------


def strides_from_csv(text: str, *, name: str) -> Strides:
    """Parse a strides file (``Strides.strides_csv``, format 1); one line naming the file if it is not one."""
    lines = text.removeprefix("\ufeff").splitlines()
    if not lines or lines[0].strip() != STRIDES_FORMAT:
        raise InputError("strides", f"{name}: not a strides file (its first line must be {STRIDES_FORMAT!r}; "
                                    "'ankle-jax gait import' writes one)")
    meta, info = {}, {}
    for ln in lines:
        body = ln.lstrip("#").strip()
        if ln.startswith("#") and " = " in body:
            k, _, v = body.partition(" = ")
            if k.startswith("stride "):
                info[k.split()[1]] = v.split()
            else:
                meta[k] = v
    try:
        mass = float(meta["mass_kg"])
    except (KeyError, ValueError):
        raise InputError("strides", f"{name}: no '# mass_kg = KG' line") from None
    cols = gait_mod._read_table(text, name)
    for c in ("stride", "percent_gait", "ankle_angle_deg", "ankle_moment_Nm_per_kg", "time_s"):
        if c not in cols:
            raise InputError("strides", f"{name}: no column {c!r} (columns: {', '.join(cols)})")
    k = cols["stride"].astype(int)
    ids = np.unique(k)
    per = [k == i for i in ids]
    if len({int(m.sum()) for m in per}) != 1:
        raise InputError("strides", f"{name}: strides of different sample counts")
    pct = cols["percent_gait"][per[0]]
    if any(not np.array_equal(cols["percent_gait"][m], pct) for m in per):
        raise InputError("strides", f"{name}: strides on different percent grids")
    dur = np.array([cols["time_s"][m][-1] - cols["time_s"][m][0] for m in per]) * 100.0 / (pct[-1] - pct[0])
    trial = tuple(info.get(str(i), ["?"])[0] for i in ids)
    start = np.array([float(info[str(i)][1]) if str(i) in info else math.nan for i in ids])
    return Strides(percent=pct, angle_deg=np.stack([cols["ankle_angle_deg"][m] for m in per]),
                   moment_Nm=np.stack([cols["ankle_moment_Nm_per_kg"][m] * mass for m in per]),
                   duration_s=dur, start_s=start, trial=trial, side=meta.get("side", ""), mass=mass,
                   files=(name,))


def load_strides(path: str | Path) -> tuple[Strides, str]:
    """(strides, sha256 of the file) of a strides file."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except (OSError, UnicodeDecodeError) as e:
        raise InputError("strides", f"cannot read {path}: {e.strerror if isinstance(e, OSError) else e}") from None
    return strides_from_csv(text, name=path.name), hashlib.sha256(text.encode()).hexdigest()


# --- a design over every stride -------------------------------------------------------------


def parse_feasible_at(value: str) -> float | None:
    """'worst' -> None (every stride); 'p95' -> 95.0 (that percentile of each constraint ratio)."""
    v = str(value).strip().lower()
    if v == "worst":
        return None
    try:
        p = float(v.removeprefix("p"))
    except ValueError:
        p = math.nan
    if not v.startswith("p") or not 0 < p <= 100:
        raise InputError("feasible_at", f"'worst' or a percentile p1..p100 (e.g. p95), got {value!r}")
    return p


@dataclasses.dataclass(frozen=True)
class StrideMetrics:
    """A design over every stride: ``per_stride`` metric -> (S,), their ``summary`` and feasibility."""

    per_stride: dict
    feasible: bool
    feasible_at: str
    strides: int

    def summary(self) -> dict:
        """metric -> {mean, sd, worst}: worst is the maximum (the minimum for a metric to maximise)."""
        out = {}
        for k, v in self.per_stride.items():
            if k in ("feasible", "valid"):
                continue
            worst = np.nanmin(v) if quantities.get(k).sense == "max" else np.nanmax(v)
            out[k] = {"mean": float(np.mean(v)), "sd": float(np.std(v, ddof=1)) if v.size > 1 else 0.0,
                      "worst": float(worst)}
        return out


@in_float64
def evaluate_strides(design: model.Design, motor, strides: Gait, options: model.ModelOptions = model.ModelOptions(),
                     *, feasible_at: str = "worst", gearing=None) -> StrideMetrics:
    """One design over every stride of ``Strides.gaits()`` (``gaitset.evaluate_stacked``: ``model.evaluate``
    vmapped over the strides; with ``gearing``, a catalog drive, ``model.evaluate_drive``, its limits and
    metrics included). Feasible at 'worst': in every stride (every limit in each); at 'pNN': the
    NN-th percentile over the strides of each limit ratio ≤ 1 (and the design valid)."""
    p = parse_feasible_at(feasible_at)
    if gearing is None:
        one = model.Design(*(np.reshape(np.asarray(x, np.float64), (1,)) for x in
                             (design.n, design.compliance, design.k_p, design.theta_eq)))
        m = gaitset_mod.evaluate_stacked(one, motor, strides, options)
        per = {k: np.asarray(v)[:, 0] for k, v in m._asdict().items()}
        constraints = model.CONSTRAINTS
    else:
        m, dm = gaitset_mod.evaluate_drive_stacked(design, motor, gearing, strides, options)
        per = {k: np.asarray(v) for k, v in {**m._asdict(), **dm._asdict()}.items()}
        constraints = gaitset_mod.drive_constraints(options, per["winding_temperature_ratio"])
    if p is None:
        feasible = bool(np.all(per["feasible"]))
    else:
        ratios = np.stack([per[c] for c in constraints])
        feasible = bool(np.all(per["valid"]) and np.all(np.percentile(ratios, p, axis=1) <= 1.0))
    return StrideMetrics(per_stride=per, feasible=feasible, feasible_at=str(feasible_at).strip().lower(),
                         strides=int(np.asarray(strides.dt).size))


# --- gait sets from groups of trials --------------------------------------------------------


def group_trials(trials: Sequence[Trial], patterns: Sequence[tuple[str, str]]) -> dict[str, list[Trial]]:
    """Trials by group: (name, glob on the IK or C3D file's name) pairs, each trial in exactly one;
    without patterns every trial is its own group (named after it)."""
    if not patterns:
        return {t.label: [t] for t in trials}
    out: dict[str, list[Trial]] = {name: [] for name, _ in patterns}
    for t in trials:
        hits = [name for name, pat in patterns if fnmatch.fnmatch(t.file, pat)]
        if len(hits) != 1:
            raise InputError("trials.group", f"{t.file} matches {len(hits)} groups "
                                             f"({', '.join(hits) or 'none'}); each trial needs exactly one")
    for t in trials:
        out[next(name for name, pat in patterns if fnmatch.fnmatch(t.file, pat))].append(t)
    empty = [k for k, v in out.items() if not v]
    if empty:
        raise InputError("trials.group", f"group {empty[0]!r} matches no trial")
    return out


def gait_set_toml(conditions: Sequence[tuple[str, str, float, int]], *, mass: float, description: str) -> str:
    """A gait-set TOML (docs: gait sets) of (name, CSV path relative to the TOML, weight, strides)."""
    def q(s):
        return '"' + str(s).replace("\\", "\\\\").replace('"', '\\"') + '"'

    out = ["# Gait set of a subject's own trials, written by 'ankle-jax gait import --as-set'.",
           f"name = {q(description)}", f"description = {q(description)}", f"mass = {mass:.10g}", ""]
    for name, csv_path, weight, count in conditions:
        out += ["[[condition]]", f"name = {q(name)}", f"gait = {q(csv_path)}",
                f"weight = {weight:.10g}  # {count} accepted strides", ""]
    return "\n".join(out)


_TOML_TOP = {"loads", "vertical_force", "trial", "weight"}
_TOML_TRIAL = {"ik", "id", "grf", "loads", "vertical_force", "group", "name", "c3d", "moment_units", "moment_positive",
               "plate_side"}


def trials_from_toml(path: str | Path) -> tuple[list, dict[str, list] | None, dict[str, float]]:
    """A trials file (docs: trials): ``[[trial]]`` tables (``ik``, ``id``, optionally ``grf``, ``loads``
    or ``vertical_force``; or ``c3d`` with optional ``moment_units``, ``moment_positive``, ``plate_side``; and
    ``group``, ``name``; paths relative to the file), a top-level ``loads`` /
    ``vertical_force`` for every trial, and an optional ``[weight]`` table of strides per day per
    group. Returns (trials, groups or None where no trial names one, weights)."""
    from ankle_jax.errors import read_toml

    path = Path(path)
    doc = read_toml(path, "trials.file")
    name = path.name

    def fail(field, msg):
        raise InputError("trials.file", f"{name}: {field}: {msg}")

    for k in doc:
        if k not in _TOML_TOP:
            fail(k, f"unknown key (known: {', '.join(sorted(_TOML_TOP))})")
    rows = doc.get("trial", [])
    if not isinstance(rows, list) or not rows or not all(isinstance(r, dict) for r in rows):
        fail("trial", "needs at least one [[trial]] table")

    def rel(field, v):
        if not isinstance(v, str) or not v:
            fail(field, "must be a file path")
        p = Path(v)
        return p if p.is_absolute() else path.parent / p

    def columns(field, v):
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not v or not all(isinstance(c, str) and c for c in v):
            fail(field, "must be a column name or a list of them")
        return tuple(v)

    top_loads = rel("loads", doc["loads"]) if "loads" in doc else None
    top_vf = columns("vertical_force", doc["vertical_force"]) if "vertical_force" in doc else ()
    trials, group_of = [], []
    for i, r in enumerate(rows):
        for k in r:
            if k not in _TOML_TRIAL:
                fail(f"trial[{i}]", f"unknown key {k!r} (known: {', '.join(sorted(_TOML_TRIAL))})")
        if "group" in r and not (isinstance(r["group"], str) and r["group"]):
            fail(f"trial[{i}].group", "must be a non-empty name")
        if "c3d" in r:
            extra = sorted(set(r) & {"ik", "id", "grf", "loads", "vertical_force"})
            if extra:
                fail(f"trial[{i}].{extra[0]}", "not with c3d (a C3D trial holds its own data)")
            if "plate_side" in r and not isinstance(r["plate_side"], str):
                fail(f"trial[{i}].plate_side", 'a string like "1=right,2=left"')
            trials.append(C3DTrial(c3d=rel(f"trial[{i}].c3d", r["c3d"]), moment_units=r.get("moment_units"),
                                   moment_positive=r.get("moment_positive", "plantarflexor"), name=r.get("name"),
                                   plate_side=r.get("plate_side")))
            group_of.append(r.get("group"))
            continue
        for k in ("moment_units", "moment_positive", "plate_side"):
            if k in r:
                fail(f"trial[{i}].{k}", "only for a c3d trial")
        for k in ("ik", "id"):
            if k not in r:
                fail(f"trial[{i}].{k}", "required (or c3d)")
        grf = rel(f"trial[{i}].grf", r["grf"]) if "grf" in r else None
        loads = rel(f"trial[{i}].loads", r["loads"]) if "loads" in r else None
        vf = columns(f"trial[{i}].vertical_force", r["vertical_force"]) if "vertical_force" in r else ()
        if grf is not None and loads is None and not vf:
            loads, vf = (top_loads, ()) if top_loads is not None else (None, top_vf)
        trials.append(Trial(ik=rel(f"trial[{i}].ik", r["ik"]), id=rel(f"trial[{i}].id", r["id"]), grf=grf,
                            loads=loads, vertical_force=vf, name=r.get("name")))
        group_of.append(r.get("group"))
    weights = doc.get("weight", {})
    if not isinstance(weights, dict) or not all(
            not isinstance(w, bool) and isinstance(w, (int, float)) and math.isfinite(w) and w >= 0
            for w in weights.values()):
        fail("weight", "a table of group = strides per day (numbers >= 0)")
    if all(g is None for g in group_of):
        if weights:
            fail("weight", "needs trials with a group")
        return trials, None, {}
    missing = next((i for i, g in enumerate(group_of) if g is None), None)
    if missing is not None:
        fail(f"trial[{missing}].group", "required when another trial names a group")
    groups: dict[str, list[Trial]] = {}
    for t, g in zip(trials, group_of):
        groups.setdefault(g, []).append(t)
    unknown = sorted(set(weights) - set(groups))
    if unknown:
        fail("weight", f"no group {unknown[0]!r} (groups: {', '.join(groups)})")
    if weights and set(weights) != set(groups):
        fail("weight", f"give every group's weight or none (missing: {', '.join(sorted(set(groups) - set(weights)))})")
    return trials, groups, {k: float(v) for k, v in weights.items()}
