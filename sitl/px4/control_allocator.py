"""Control allocation of the PX4-like: torques and thrust to four motors, desaturated in PX4's order.

Follows src/modules/control_allocator/ControlAllocation/ControlAllocationPseudoInverse.cpp (the
effectiveness of the CA_ROTORn_PX/PY/KM geometry inverted, its columns normalised as
updateControlAllocationMatrixScale does) and ControlAllocationSequentialDesaturation.cpp (airmode off:
thrust may only be reduced, then roll and pitch are reduced, then yaw is added and reduced, with 15 %
headroom above full, then thrust reduced again) at PX4 02e73e3b. Outputs are used linearly
(THR_MDL_FAC 0).

Canonical motor order (both families): 0 front-right CCW, 1 rear-left CCW, 2 front-left CW,
3 rear-right CW. Body axes FRD: positive roll lowers the right side, positive pitch raises the nose,
positive yaw turns the nose right. A CCW propeller's drag torque yaws the body clockwise (positive).

`allocate` also runs in C, with the rate controller, where `make setup` built sitl/px4/_px4rate.c.
"""
from __future__ import annotations


def _inv4(m):
    """Inverse of a 4x4 matrix (list of rows) by Gauss-Jordan elimination."""
    n = 4
    a = [list(row) + [1.0 if i == j else 0.0 for j in range(n)] for i, row in enumerate(m)]
    for c in range(n):
        piv = max(range(c, n), key=lambda r: abs(a[r][c]))
        if abs(a[piv][c]) < 1e-12:
            raise ValueError("singular rotor geometry")
        a[c], a[piv] = a[piv], a[c]
        inv = 1.0 / a[c][c]
        a[c] = [v * inv for v in a[c]]
        for r in range(n):
            if r != c:
                f = a[r][c]
                if f != 0.0:
                    a[r] = [vr - f * vc for vr, vc in zip(a[r], a[c])]
    return [row[n:] for row in a]


class Px4Allocator:
    """PX4-style control allocation for four rotors: torques (-1..1) and thrust (0..1) -> motors."""

    def __init__(self, px, py, km, ct: float = 6.5):
        self.configure(px, py, km, ct)
        self.out = [0.0, 0.0, 0.0, 0.0]            # the motors of the last allocation (actuator_motors)
        self.sat_pos = [False, False, False]
        self.sat_neg = [False, False, False]

    def configure(self, px, py, km, ct: float = 6.5) -> None:
        # effectiveness rows: roll, pitch, yaw moments and collective thrust (up positive)
        B = [[-ct * py[i] for i in range(4)],
             [ct * px[i] for i in range(4)],
             [ct * km[i] for i in range(4)],
             [ct for _ in range(4)]]
        mix = _inv4(B)                    # 4 motors x 4 axes
        # normalisation as ControlAllocationPseudoInverse::updateControlAllocationMatrixScale
        def nz(col):
            return sum(1 for i in range(4) if abs(mix[i][col]) > 1e-3)
        rs = (sum(mix[i][0] ** 2 for i in range(4)) / (nz(0) / 2.0)) ** 0.5 if nz(0) else 1.0
        ps = (sum(mix[i][1] ** 2 for i in range(4)) / (nz(1) / 2.0)) ** 0.5 if nz(1) else 1.0
        rp = max(rs, ps)
        ys = max(mix[i][2] for i in range(4)) or 1.0
        ts = sum(abs(mix[i][3]) for i in range(4)) / 4.0
        self.mr = tuple(mix[i][0] / rp for i in range(4))
        self.mp = tuple(mix[i][1] / rp for i in range(4))
        self.my = tuple(mix[i][2] / ys for i in range(4))
        self.mt = tuple(mix[i][3] / ts for i in range(4))

    @staticmethod
    def _gain(vec, sp, lo: float, hi: float) -> float:
        kmin = 0.0
        kmax = 0.0
        for i in range(4):
            d = vec[i]
            if -1e-7 < d < 1e-7:
                continue
            s = sp[i]
            if s < lo:
                k = (lo - s) / d
                if k < kmin:
                    kmin = k
                if k > kmax:
                    kmax = k
            if s > hi:
                k = (hi - s) / d
                if k < kmin:
                    kmin = k
                if k > kmax:
                    kmax = k
        return kmin + kmax

    def _desat(self, sp, vec, lo: float, hi: float, reduce_only: bool = False) -> None:
        g = self._gain(vec, sp, lo, hi)
        if reduce_only and g > 0.0:
            return
        for i in range(4):
            sp[i] += g * vec[i]
        g = 0.5 * self._gain(vec, sp, lo, hi)
        if reduce_only and g > 0.0:
            return
        for i in range(4):
            sp[i] += g * vec[i]

    def allocate(self, roll: float, pitch: float, yaw: float, thrust: float, out: list) -> None:
        mr, mp, my, mt = self.mr, self.mp, self.my, self.mt
        s0 = mr[0] * roll + mp[0] * pitch + mt[0] * thrust
        s1 = mr[1] * roll + mp[1] * pitch + mt[1] * thrust
        s2 = mr[2] * roll + mp[2] * pitch + mt[2] * thrust
        s3 = mr[3] * roll + mp[3] * pitch + mt[3] * thrust
        if 0.0 <= s0 <= 1.0 and 0.0 <= s1 <= 1.0 and 0.0 <= s2 <= 1.0 and 0.0 <= s3 <= 1.0:
            # fast path: nothing saturates without yaw, and with yaw every desaturation gain is 0
            y0 = s0 + my[0] * yaw
            y1 = s1 + my[1] * yaw
            y2 = s2 + my[2] * yaw
            y3 = s3 + my[3] * yaw
            if 0.0 <= y0 <= 1.0 and 0.0 <= y1 <= 1.0 and 0.0 <= y2 <= 1.0 and 0.0 <= y3 <= 1.0:
                out[0], out[1], out[2], out[3] = y0, y1, y2, y3
                sat_pos, sat_neg = self.sat_pos, self.sat_neg
                sat_pos[0] = sat_pos[1] = sat_pos[2] = sat_neg[0] = sat_neg[1] = sat_neg[2] = False
                return
        sp = [s0, s1, s2, s3]
        self._desat(sp, mt, 0.0, 1.0, True)
        self._desat(sp, mr, 0.0, 1.0)
        self._desat(sp, mp, 0.0, 1.0)
        for i in range(4):
            sp[i] += my[i] * yaw
        self._desat(sp, my, 0.0, 1.15)
        self._desat(sp, mt, 0.0, 1.0, True)
        # saturation flags per axis for the rate controller's anti-windup
        sat_pos = self.sat_pos
        sat_neg = self.sat_neg
        for a in range(3):
            sat_pos[a] = sat_neg[a] = False
        for i in range(4):
            v = sp[i]
            if v > 1.0:
                v = 1.0
            elif v < 0.0:
                v = 0.0
            else:
                out[i] = v
                continue
            out[i] = v
            hi = sp[i] >= 1.0
            for a, m in ((0, mr), (1, mp), (2, my)):
                c = m[i]
                if c > 1e-6:
                    if hi:
                        sat_pos[a] = True
                    else:
                        sat_neg[a] = True
                elif c < -1e-6:
                    if hi:
                        sat_neg[a] = True
                    else:
                        sat_pos[a] = True
