"""Online identification of the discrete cylinder model (paper §3.2, eqs. 7–15; docs/design.md §5.2).

Model (eq. 7, generalised to configurable orders and delay)::

    y(k) + a1 y(k-1) + ... + a_na y(k-na) = b1 u(k-delay) + ... + b_nb u(k-delay-nb+1) + d

with ``y`` the cylinder displacement (m), ``u`` the valve current (A), ``d`` an optional
constant disturbance (m per sample step). Least-squares form ``y(k) = φ(k)ᵀθ + e(k)``,

    φ(k) = [-y(k-1), ..., -y(k-na), u(k-delay), ..., u(k-delay-nb+1) (, 1)]
    θ    = [a1, ..., a_na, b1, ..., b_nb (, d)]

**Correction 1 (eq. 9).** The paper's φ omits the input; it is included here.

Three estimators, one class each, all with the same ``update(phi, y)`` interface:

* :class:`RLSFF` — recursive least squares with forgetting factor λ (eqs. 10–12):
  ``ε = y − φᵀθ̂(k−1)``, ``K = Pφ/(λ + φᵀPφ)``, ``θ̂ = θ̂ + Kε``, ``P = (P − KφᵀP)/λ``,
  ``J(k) = λJ(k−1) + λε²/(λ + φᵀPφ)`` (the exactly weighted LS cost).
  Under white *output* measurement noise the equation error ``e = A(q)v`` is coloured and
  correlated with φ, so θ̂ is biased.
* :class:`BCRLSFF` — bias-compensated RLS with forgetting factor (eq. 13)::

      θ̂c(k) = θ̂(k) + N(k) σ̂²(k) P(k) D θ̂c(k−1),   D = diag(I_na, 0)
      σ̂²(k) = J(k) / (N(k) [1 + θ̂c(k−1)ᵀ D θ̂(k)])

  **Correction 2 (eq. 13).** With forgetting, the sample count ``k`` of the paper is the
  effective memory ``N(k) = λN(k−1) + 1`` (``= k`` for λ = 1). The product ``N σ̂² P`` — and
  therefore θ̂c — is the same either way; only the reported σ̂² needs the right ``N``.
  The transposes missing in the print are restored.
* :class:`ImprovedBCRLSFF` — the paper's "mean" improvement (eqs. 14–15). **Correction 3.**
  Eq. 14 read literally, ``θ̂(k) = θ̂(k−1) + K(k)·mean(ε)`` with the gain of the current raw
  regressor, pairs each gain with innovations of other samples and does not converge
  (measured in development on the ARX system of ``test_identification.py``: parameter
  errors of several hundred per cent). The
  intended, consistent form: the moving-window mean (length W) of the innovation evaluated
  at the current estimate is, by linearity, ``mean(y) − mean(φ)ᵀθ̂(k−1)``, so the recursion
  runs on the window-mean equation ``ȳ(k) = φ̄(k)ᵀθ + w̄(k)`` with the gain built from φ̄.
  The window mean correlates the noise over W samples, so D of eq. 13 becomes the noise
  autocorrelation of the mean filter, ``r(m) = (W−|m|)/W²``:

      θ̂c(k) = θ̂(k) + mean_W[ N σ̂² P (Q θ̂c(k−1) + ρ) ]          (eq. 15)
      σ̂²(k) = J / (N [θ̄ᵀ R θ̄ + (ρ + Qθ̂c(k−1))ᵀ (θ̂(k) − θ̂c(k−1))]),  θ̄ = [1, a(θ̂c(k−1))]

  with ``Q_ij = r(|i−j|)`` over the output coefficients, ``ρ_i = r(i)``, ``R_ij = r(|i−j|)``
  (i, j = 0..na). For W = 1 this is exactly :class:`BCRLSFF`. The mean divides the energy
  an outlier puts into J (hence into σ̂² and the compensation) by W, which is the
  robustness the paper claims for it.

Numerical safeguards (all estimators, over hours of data):

* P is symmetrised every update and checked (finite, positive diagonal; Cholesky every
  ``check_every`` updates); a failed check resets P to ``p0·I`` and counts ``p_resets``.
* Anti-windup: when trace(P) exceeds ``p_max`` (poor excitation with λ < 1 makes P grow as
  λ⁻ᵏ in unexcited directions) the update does not forget (λ = 1 for that step).
* Excitation gate (streaming path, ``min_input_std``): while the standard deviation of the
  input over the last ``excitation_window`` samples is below the threshold the estimator
  does not learn (θ, P, J frozen). Without it, a long hold with sensor noise only is "data"
  in which the output lags are pure noise, and a forgetting estimator forgets the model.
* Optional outlier guard in the streaming path :meth:`RLSFF.step` (``outlier_threshold`` c,
  off by default so the three methods stay the paper's): a sample whose a-priori innovation
  exceeds c times the running innovation RMS is replaced by the one-step prediction *before*
  it enters the update and the regressor history. (Down-weighting the update alone is not
  enough for errors-in-variables models: the spike would still sit in the next na
  regressors and corrupt the bias compensation.) The running RMS still grows by the clipped
  value, so a real plant change stops looking like an outlier within tens of samples.
* The bias compensation starts after ``warmup`` samples (before that P holds the prior, not
  the data) and is skipped when its denominator or result is not usable.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Sequence

import numpy as np

METHODS: tuple[str, ...] = ('rls', 'bcrls', 'improved')


# --- model structure ------------------------------------------------------------------

@dataclass(frozen=True)
class ArxStructure:
    """Orders of model (7): ``na`` output lags, ``nb`` input taps from ``delay`` samples back,
    and whether the constant disturbance ``d`` is estimated."""

    na: int = 3
    nb: int = 1
    delay: int = 1
    estimate_d: bool = False

    def __post_init__(self) -> None:
        if not (1 <= self.na <= 10):
            raise ValueError(f'na must be in 1..10, got {self.na}')
        if not (1 <= self.nb <= 10):
            raise ValueError(f'nb must be in 1..10, got {self.nb}')
        if not (1 <= self.delay <= 50):
            raise ValueError(f'delay must be in 1..50 samples (ZOH sampling), got {self.delay}')

    @property
    def n_params(self) -> int:
        return self.na + self.nb + int(self.estimate_d)

    @property
    def names(self) -> tuple[str, ...]:
        names = [f'a{i + 1}' for i in range(self.na)] + [f'b{j + 1}' for j in range(self.nb)]
        return tuple(names + (['d'] if self.estimate_d else []))

    @property
    def u_history(self) -> int:
        """How many past inputs (u(k-1), u(k-2), ...) a regressor needs."""
        return self.delay + self.nb - 1

    @property
    def is_eq7(self) -> bool:
        """True when θ maps onto the published ``[a1, a2, a3, b1, d]`` of eq. 7."""
        return self.na <= 3 and self.nb == 1 and self.delay == 1

    def regressors(self, u: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """All regressors of a record: returns (Φ, target) for k = first usable .. N-1.

        ``u[k]`` is the input applied from sample k to k+1 (A), ``y[k]`` the output at k (m).
        """
        u = np.asarray(u, dtype=float)
        y = np.asarray(y, dtype=float)
        start = max(self.na, self.delay + self.nb - 1)
        n = y.size - start
        if n <= 0:
            return np.zeros((0, self.n_params)), np.zeros(0)
        k = np.arange(start, y.size)
        cols = [-y[k - i] for i in range(1, self.na + 1)]
        cols += [u[k - self.delay - j] for j in range(self.nb)]
        if self.estimate_d:
            cols.append(np.ones(n))
        return np.column_stack(cols), y[start:]

    def to_model_vector(self, theta: Sequence[float]) -> np.ndarray:
        """θ as the published ``[a1, a2, a3, b1, d]`` (missing output lags are 0)."""
        if not self.is_eq7:
            raise ValueError(f'structure na={self.na}, nb={self.nb}, delay={self.delay} '
                             'does not map onto eq. 7 [a1, a2, a3, b1, d]')
        theta = np.asarray(theta, dtype=float)
        a = np.zeros(3)
        a[:self.na] = theta[:self.na]
        d = theta[-1] if self.estimate_d else 0.0
        return np.array([a[0], a[1], a[2], theta[self.na], d])

class RegressorBuffer:
    """Builds φ(k) from a stream of ``(y(k), u(k−1))`` pairs for one cylinder.

    ``build(u_prev)`` stores u(k−1) and returns φ(k) (None while the history fills; an
    unknown input ``None`` restarts the input history), ``append(y_k)`` then stores the output
    actually used; ``push`` does both. Call :meth:`reset` after a gap in the samples.
    """

    def __init__(self, structure: ArxStructure) -> None:
        self.structure = structure
        self._y: deque[float] = deque(maxlen=structure.na)
        self._u: deque[float] = deque(maxlen=max(structure.u_history, 1))

    def reset(self) -> None:
        self._y.clear()
        self._u.clear()

    def build(self, u_prev: float | None) -> np.ndarray | None:
        s = self.structure
        if u_prev is None:
            self._u.clear()
        else:
            self._u.appendleft(float(u_prev))      # _u[0] = u(k-1), _u[1] = u(k-2), ...
        if len(self._y) < s.na or len(self._u) < s.u_history:
            return None
        values = [-v for v in self._y]               # _y[0] = y(k-1)
        values += [self._u[s.delay + j - 1] for j in range(s.nb)]   # u(k - delay - j)
        if s.estimate_d:
            values.append(1.0)
        return np.asarray(values)

    def append(self, y_k: float) -> None:
        self._y.appendleft(float(y_k))

    def push(self, y_k: float, u_prev: float | None) -> np.ndarray | None:
        phi = self.build(u_prev)
        self.append(y_k)
        return phi


# --- configuration and state ----------------------------------------------------------

@dataclass(frozen=True)
class EstimatorConfig:
    """Settings shared by the three estimators (dimensionless unless stated).

    forgetting_factor: λ in (0, 1]; effective memory 1/(1−λ) samples.
    window: W, samples of the moving-window mean (improved method only).
    p0: initial covariance ``P(0) = p0·I`` (units of 1/φ²; large = weak prior).
    p_max: trace(P) above which forgetting pauses (anti-windup); default ``10·n·p0``.
    warmup: samples before bias compensation starts.
    outlier_threshold: winsorising threshold in running innovation-RMS units, None = off.
    check_every: updates between full Cholesky checks of P.
    bc_margin: bound on the contraction ``N σ̂² ρ(PQ)`` of the bias-compensation recursion
        (< 1); lower = less compensation in poorly excited directions.
    min_input_std: input standard deviation (A) below which learning pauses, None = off.
    excitation_window: samples over which the input standard deviation is measured.
    u_scale: the input enters the regressor as u/u_scale (e.g. the rated 0.04 A) so that p0
        suits all parameters; θ is always reported in physical units.
    theta0: initial θ in physical units (default zeros).
    """

    structure: ArxStructure = ArxStructure()
    forgetting_factor: float = 0.999
    window: int = 20
    p0: float = 1e6
    p_max: float | None = None
    warmup: int = 100
    outlier_threshold: float | None = None
    check_every: int = 500
    bc_margin: float = 0.99
    min_input_std: float | None = None
    excitation_window: int = 100
    u_scale: float = 1.0
    theta0: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (0.5 < self.forgetting_factor <= 1.0):
            raise ValueError(f'forgetting_factor must be in (0.5, 1], got {self.forgetting_factor}')
        if not (1 <= self.window <= 10_000):
            raise ValueError(f'window must be in 1..10000, got {self.window}')
        if not (np.isfinite(self.p0) and self.p0 > 0):
            raise ValueError(f'p0 must be > 0, got {self.p0}')
        if self.p_max is not None and not self.p_max > 0:
            raise ValueError(f'p_max must be > 0, got {self.p_max}')
        if self.outlier_threshold is not None and not self.outlier_threshold > 0:
            raise ValueError(f'outlier_threshold must be > 0 or None, got {self.outlier_threshold}')
        if not (0.0 < self.bc_margin < 1.0):
            raise ValueError(f'bc_margin must be in (0, 1), got {self.bc_margin}')
        if self.min_input_std is not None and not self.min_input_std >= 0:
            raise ValueError(f'min_input_std must be >= 0 or None, got {self.min_input_std}')
        if not self.excitation_window >= 1:
            raise ValueError(f'excitation_window must be >= 1, got {self.excitation_window}')
        if not (np.isfinite(self.u_scale) and self.u_scale > 0):
            raise ValueError(f'u_scale must be > 0, got {self.u_scale}')
        if self.theta0 is not None and len(self.theta0) != self.structure.n_params:
            raise ValueError(f'theta0 needs {self.structure.n_params} values')

    @property
    def trace_cap(self) -> float:
        return self.p_max if self.p_max is not None else 10.0 * self.structure.n_params * self.p0


@dataclass
class EstimatorState:
    """Recursive state. ``theta_ls`` is the plain RLS estimate, ``theta`` the one reported
    (θ̂c for the bias-compensated methods)."""

    theta_ls: np.ndarray
    theta: np.ndarray
    P: np.ndarray
    J: float = 0.0              # weighted LS cost (eq. 10) including the prior term, m²
    n_eff: float = 0.0          # effective sample count N(k) = λN(k−1) + 1
    prior_weight: float = 1.0   # Πλ: weight left on the prior P(0)⁻¹ = I/p0 at theta_prior
    theta_prior: np.ndarray | None = None   # centre of the prior (θ0, or θ at a P reset)
    samples: int = 0            # updates accepted
    sigma2: float = 0.0         # σ̂², estimated output-noise variance (m²)
    innovation: float = 0.0     # last a-priori innovation ε (m)
    innovation_ms: float = 0.0  # running mean square of ε (≈ 200-sample memory, m²)
    outliers: int = 0           # samples rejected by the outlier guard
    gated: int = 0              # samples not learnt from (input excitation below threshold)
    u_mean: float = 0.0         # running mean of the input (A), excitation gate
    u_ms: float = 0.0           # running mean square of the input deviation (A²)
    learning: bool = True       # the excitation gate is open
    p_resets: int = 0           # covariance resets after a failed check
    frozen: int = 0             # updates that skipped forgetting (anti-windup)


@dataclass(frozen=True)
class UpdateResult:
    innovation: float   # a-priori innovation ε(k) = y(k) − φ(k)ᵀθ̂(k−1) of the raw sample (m)
    outlier: bool = False   # the sample was rejected by the outlier guard (step() only)


# --- estimators -----------------------------------------------------------------------

class RLSFF:
    """Recursive least squares with forgetting factor (paper eqs. 10–12)."""

    method = 'rls'

    def __init__(self, config: EstimatorConfig = EstimatorConfig()) -> None:
        self.config = config
        self.structure = config.structure
        s = self.structure
        # Internal θ has b scaled by u_scale (φ carries u/u_scale): θ_phys = θ_int * _to_phys.
        self._to_phys = np.ones(s.n_params)
        self._to_phys[s.na:s.na + s.nb] = 1.0 / config.u_scale
        self.state = self._initial_state()
        self.regressor = RegressorBuffer(config.structure)

    # -- public API
    def reset(self) -> None:
        """Forget everything: θ to θ0, P to p0·I, costs and history to zero."""
        self.state = self._initial_state()
        self.regressor.reset()

    def reset_covariance(self) -> None:
        """Re-open adaptation (e.g. after a known plant change) keeping θ."""
        st = self.state
        st.J = self.data_cost
        st.P = np.eye(self.structure.n_params) * self.config.p0
        st.theta_prior = st.theta_ls.copy()
        st.prior_weight = 1.0
        st.p_resets += 1

    @property
    def data_cost(self) -> float:
        """The weighted LS cost of the data alone, m²: J(k) of the recursion (eq. 10) is the
        minimum of data cost + λᵏ‖θ − θ0‖²/p0, so the prior term is taken off. Without this
        the start-up transient sits in J (and in σ̂²) for ~1/(1−λ) samples."""
        st = self.state
        offset = st.theta_ls - st.theta_prior
        return max(st.J - st.prior_weight * float(offset @ offset) / self.config.p0, 0.0)

    def restart(self) -> None:
        """After a gap in the samples: drop the regressor history (and the improved method's
        window) but keep θ and P."""
        self.regressor.reset()
        self.restart_window()

    def restart_window(self) -> None:
        """Drop the moving window (only the improved method keeps one)."""

    def step(self, y_k: float, u_prev: float | None) -> UpdateResult | None:
        """Streaming use: output y(k) (m) and the input u(k−1) applied since the previous
        sample (A; None if unknown). Builds φ(k), applies the outlier guard, updates.
        Returns None while the regressor history fills. Non-finite values raise ValueError
        and change nothing."""
        if not np.isfinite(y_k) or (u_prev is not None and not np.isfinite(u_prev)):
            raise ValueError(f'y and u must be finite, got y={y_k}, u={u_prev}')
        phi = self.regressor.build(None if u_prev is None else u_prev / self.config.u_scale)
        st, c = self.state, self.config.outlier_threshold
        if u_prev is not None:
            alpha = 1.0 / self.config.excitation_window
            deviation = u_prev - st.u_mean
            st.u_mean += alpha * deviation
            st.u_ms += alpha * (deviation * deviation - st.u_ms)
        if self.config.min_input_std is not None:
            st.learning = st.u_ms >= self.config.min_input_std ** 2
        if phi is None:
            self.regressor.append(y_k)
            return None
        prediction = float(phi @ st.theta_ls)
        eps = float(y_k) - prediction
        if (c is not None and st.samples >= self.config.warmup and st.innovation_ms > 0
                and abs(eps) > c * np.sqrt(st.innovation_ms)):
            # Reject: the prediction stands in for the sample, here and in later regressors;
            # the innovation RMS still grows (by the clipped value) so a real plant change
            # soon stops looking like an outlier.
            st.outliers += 1
            self.regressor.append(prediction)
            self._update(phi, prediction, np.copysign(c * np.sqrt(st.innovation_ms), eps))
            return UpdateResult(eps, True)
        self.regressor.append(y_k)
        self._update(phi, float(y_k), eps)
        return UpdateResult(eps)

    @property
    def theta(self) -> np.ndarray:
        """The reported estimate in physical units (θ̂c for the bias-compensated methods)."""
        return self.state.theta * self._to_phys

    @property
    def theta_ls(self) -> np.ndarray:
        """The plain RLS estimate underneath, physical units."""
        return self.state.theta_ls * self._to_phys

    @property
    def trace_p(self) -> float:
        return float(np.trace(self.state.P))

    @property
    def learnt_samples(self) -> int:
        """Samples the recursion learnt from (gated samples are counted apart, in
        ``state.gated``, and never subtracted)."""
        return int(self.state.samples)

    @property
    def sigma2(self) -> float:
        """Estimated output-noise variance σ̂² (m²); RLS only has the residual variance."""
        return self.state.sigma2

    def excitation(self) -> float:
        """Persistent-excitation level in [0, 1]: smallest eigenvalue of the normalised
        information matrix (correlation form of P⁻¹). 0 = some direction unexcited."""
        try:
            info = np.linalg.inv(self.state.P)
        except np.linalg.LinAlgError:
            return 0.0
        diag = np.sqrt(np.clip(np.diag(info), 1e-300, None))
        corr = info / np.outer(diag, diag)
        return float(max(np.linalg.eigvalsh(0.5 * (corr + corr.T))[0], 0.0))

    def update(self, phi: np.ndarray, y: float) -> UpdateResult:
        """One sample: regressor φ(k) (see module docstring, input entries already divided
        by ``u_scale``) and output y(k) (m). No outlier guard or gate: see :meth:`step`."""
        phi = np.asarray(phi, dtype=float)
        if phi.shape != (self.structure.n_params,):
            raise ValueError(f'phi must have {self.structure.n_params} values, got {phi.shape}')
        if not (np.all(np.isfinite(phi)) and np.isfinite(y)):
            raise ValueError('phi and y must be finite')
        innovation = float(y - phi @ self.state.theta_ls)
        self._update(phi, float(y), innovation)
        return UpdateResult(innovation)

    def _update(self, phi: np.ndarray, y: float, innovation: float) -> None:
        self._rls_step(phi, y, innovation)
        self._after_rls()

    # -- internals
    def _initial_state(self) -> EstimatorState:
        n = self.structure.n_params
        theta0 = (np.asarray(self.config.theta0, dtype=float) / self._to_phys
                  if self.config.theta0 is not None else np.zeros(n))
        return EstimatorState(theta_ls=theta0.copy(), theta=theta0.copy(),
                              P=np.eye(n) * self.config.p0, theta_prior=theta0.copy())

    def _rls_step(self, phi: np.ndarray, y: float, innovation: float) -> None:
        """Eqs. 10–12 on (φ, y) with the covariance guards; ``innovation`` is the raw
        sample's, for the diagnostics."""
        cfg, st = self.config, self.state
        if not st.learning:
            st.gated += 1
            st.innovation = innovation
            return
        lam = cfg.forgetting_factor
        P = st.P
        if lam < 1.0 and P.trace() > cfg.trace_cap:
            lam = 1.0
            st.frozen += 1
        eps = y - phi @ st.theta_ls
        Pphi = P @ phi
        den = lam + float(phi @ Pphi)
        K = Pphi / den
        st.theta_ls = st.theta_ls + K * eps
        P = (P - np.outer(K, Pphi)) / lam
        P = 0.5 * (P + P.T)
        st.J = lam * st.J + lam * eps * eps / den
        st.n_eff = lam * st.n_eff + 1.0
        st.prior_weight *= lam
        st.samples += 1
        st.innovation = innovation
        alpha = 1.0 / min(st.samples, 200)
        st.innovation_ms += alpha * (innovation * innovation - st.innovation_ms)
        diag = np.diag(P)
        st.P = P
        if (not np.all(np.isfinite(P)) or np.any(diag <= 0.0) or not np.all(np.isfinite(st.theta_ls))
                or (st.samples % cfg.check_every == 0 and not _is_positive_definite(P))):
            if not np.all(np.isfinite(st.theta_ls)):
                st.theta_ls = st.theta.copy() if np.all(np.isfinite(st.theta)) else \
                    np.zeros(self.structure.n_params)
            if not np.isfinite(st.J):
                st.J = 0.0
            self.reset_covariance()

    def _after_rls(self) -> None:
        st = self.state
        st.theta = st.theta_ls.copy()
        na = self.structure.na
        st.sigma2 = self.data_cost / st.n_eff / (1.0 + float(st.theta[:na] @ st.theta[:na])) \
            if st.n_eff > 0 else 0.0


def _is_positive_definite(P: np.ndarray) -> bool:
    try:
        np.linalg.cholesky(P)
        return True
    except np.linalg.LinAlgError:
        return False


def mean_filter_autocorrelation(window: int, lags: int) -> np.ndarray:
    """r(m) = (W − |m|)/W² for m = 0..lags: autocorrelation of a W-sample moving mean of
    unit-variance white noise."""
    m = np.arange(lags + 1)
    return np.where(m < window, (window - m) / float(window) ** 2, 0.0)


class BCRLSFF(RLSFF):
    """Bias-compensated RLS with forgetting factor (paper eq. 13, with corrections)."""

    method = 'bcrls'
    _data_window = 1     # moving-window mean of the data (eq. 14): 1 = none
    _comp_window = 1     # moving-window mean of the compensation term (eq. 15): 1 = none

    def __init__(self, config: EstimatorConfig = EstimatorConfig()) -> None:
        super().__init__(config)
        n, na = self.structure.n_params, self.structure.na
        r = mean_filter_autocorrelation(self._data_window, na)
        lag = np.abs(np.subtract.outer(np.arange(na + 1), np.arange(na + 1)))
        self._R = r[lag]                             # (na+1)²: noise correlation of [y, φ_y]
        self._Q = np.zeros((n, n))
        self._Q[:na, :na] = self._R[1:, 1:]          # D of eq. 13 for W = 1
        self._rho = np.zeros(n)
        self._rho[:na] = r[1:]                       # 0 for W = 1
        # Q over the output block as L Lᵀ: N·eig(Lᵀ P L) bounds σ̂² (see _after_rls).
        q_vals, q_vecs = np.linalg.eigh(self._Q[:na, :na])
        self._Lq = q_vecs * np.sqrt(np.clip(q_vals, 0.0, None))
        self._comp: deque[np.ndarray] = deque(maxlen=self._comp_window)
        self._comp_sum = np.zeros(n)

    def reset(self) -> None:
        super().reset()
        self._comp.clear()
        self._comp_sum = np.zeros(self.structure.n_params)

    def _after_rls(self) -> None:
        st, na = self.state, self.structure.na
        if st.n_eff <= 0:
            return
        theta_c = st.theta                           # θ̂c(k−1)
        theta_bar = np.concatenate(([1.0], theta_c[:na]))
        g = self._Q @ theta_c + self._rho
        den = float(theta_bar @ self._R @ theta_bar + g @ (st.theta_ls - theta_c))
        if den > 1e-6 * float(theta_bar @ self._R @ theta_bar):
            st.sigma2 = self.data_cost / (st.n_eff * den)
        # The noise part σ²Q of the information matrix cannot exceed the whole of it:
        # σ² < 1/μ, μ = max eig(N P Q). Near that bound the compensation divides by ~0
        # (an unexcited direction); keep σ̂² ≤ bc_margin/μ so eq. 13 stays a contraction.
        P_oo = st.P[:na, :na]
        mu = st.n_eff * float(np.linalg.eigvalsh(self._Lq.T @ P_oo @ self._Lq)[-1])
        sigma2 = min(st.sigma2, self.config.bc_margin / mu) if mu > 0 else st.sigma2
        if st.samples < self.config.warmup:
            st.theta = st.theta_ls.copy()
            return
        compensation = st.n_eff * sigma2 * (st.P @ g)
        if not np.all(np.isfinite(compensation)):
            return
        if len(self._comp) == self._comp.maxlen:
            self._comp_sum -= self._comp[0]
        self._comp.append(compensation)
        self._comp_sum += compensation
        if st.samples % 1024 == 0:                   # drop accumulated rounding
            self._comp_sum = np.sum(self._comp, axis=0)
        theta_new = st.theta_ls + self._comp_sum / len(self._comp)
        if np.all(np.isfinite(theta_new)):
            st.theta = theta_new


class ImprovedBCRLSFF(BCRLSFF):
    """The paper's improved BCRLS-FF: moving-window mean of the innovation (eq. 14, as the
    window-mean equation) and of the compensation term (eq. 15). See the module docstring."""

    method = 'improved'

    def __init__(self, config: EstimatorConfig = EstimatorConfig()) -> None:
        self._data_window = self._comp_window = config.window
        super().__init__(config)
        n = self.structure.n_params
        self._buf = np.zeros((config.window, n + 1))   # rows [y, φ]
        self._fill = 0
        self._pos = 0
        self._sum = np.zeros(n + 1)
        self._count = 0

    def reset(self) -> None:
        super().reset()
        self.restart_window()

    def restart_window(self) -> None:
        self._buf[:] = 0.0
        self._fill = self._pos = self._count = 0
        self._sum = np.zeros(self.structure.n_params + 1)

    def _update(self, phi: np.ndarray, y: float, innovation: float) -> None:
        W = self.config.window
        row = np.concatenate(([y], phi))
        self._sum += row - self._buf[self._pos]
        self._buf[self._pos] = row
        self._pos = (self._pos + 1) % W
        self._fill = min(self._fill + 1, W)
        self._count += 1
        if self._count % 4096 == 0:                  # drop accumulated rounding
            self._sum = self._buf[:self._fill].sum(axis=0)
        if self._fill < W:
            return
        mean = self._sum / W
        self._rls_step(mean[1:], float(mean[0]), innovation)
        self._after_rls()


_CLASSES = {'rls': RLSFF, 'bcrls': BCRLSFF, 'improved': ImprovedBCRLSFF}


def make_estimator(method: str, config: EstimatorConfig = EstimatorConfig()) -> RLSFF:
    """Factory: ``method`` in :data:`METHODS`."""
    if method not in _CLASSES:
        raise ValueError(f'method must be one of {METHODS}, got {method!r}')
    return _CLASSES[method](config)


# --- batch use and model quality -------------------------------------------------------

@dataclass
class BatchResult:
    method: str
    theta: np.ndarray               # final estimate
    history: np.ndarray             # θ after each regressor k = start..N-1 (rows)
    innovations: np.ndarray         # a-priori innovations (m)
    estimator: RLSFF = field(repr=False)


def run_estimator(method: str, u: np.ndarray, y: np.ndarray,
                  config: EstimatorConfig = EstimatorConfig(),
                  keep_history: bool = True) -> BatchResult:
    """Run one estimator over a record; ``u[k]`` applied from sample k to k+1 (A), ``y[k]`` (m)."""
    u = np.asarray(u, dtype=float)
    y = np.asarray(y, dtype=float)
    if u.shape != y.shape or u.ndim != 1:
        raise ValueError(f'u and y must be 1-D and the same length, got {u.shape}, {y.shape}')
    est = make_estimator(method, config)
    history, innovations = [], []
    for k in range(y.size):
        result = est.step(y[k], u[k - 1] if k > 0 else None)
        if result is None:
            continue
        innovations.append(result.innovation)
        if keep_history:
            history.append(est.theta)
    n = config.structure.n_params
    return BatchResult(method, est.theta, np.array(history).reshape(-1, n) if keep_history
                       else np.zeros((0, n)), np.asarray(innovations), est)


def predict_one_step(theta: np.ndarray, u: np.ndarray, y: np.ndarray,
                     structure: ArxStructure = ArxStructure()) -> np.ndarray:
    """One-step-ahead prediction ŷ(k) = φ(k)ᵀθ; the first samples (no history) copy y (m)."""
    Phi, _ = structure.regressors(u, y)
    pred = np.asarray(y, dtype=float).copy()
    pred[len(pred) - len(Phi):] = Phi @ np.asarray(theta, dtype=float)
    return pred


def simulate(theta: np.ndarray, u: np.ndarray, y_init: np.ndarray,
             structure: ArxStructure = ArxStructure()) -> np.ndarray:
    """Free-run simulation of model (7) driven by ``u``, started from the first samples of
    ``y_init`` (the measured output supplies the initial conditions only), m."""
    from scipy.signal import lfilter, lfiltic
    theta = np.asarray(theta, dtype=float)
    u = np.asarray(u, dtype=float)
    y_init = np.asarray(y_init, dtype=float)
    s = structure
    n = u.size
    start = max(s.na, s.delay + s.nb - 1)
    a = np.concatenate(([1.0], theta[:s.na]))
    b = np.zeros(s.delay + s.nb)
    b[s.delay:] = theta[s.na:s.na + s.nb]
    d = theta[-1] if s.estimate_d else 0.0
    # Input sequence including the constant disturbance as an extra unit input.
    drive = lfilter(b, [1.0], u)
    if d:
        drive = drive + d
    out = np.zeros(n)
    out[:start] = y_init[:start]
    if n <= start:
        return out
    # Run the recursion from `start` with initial conditions from the measured start.
    past_y = y_init[start - 1::-1][:s.na] if start > 0 else np.zeros(0)
    zi = lfiltic([1.0], a, past_y)
    out[start:], _ = lfilter([1.0], a, drive[start:], zi=zi)
    return out


def rmse(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def simulation_fit(theta: np.ndarray, u: np.ndarray, y: np.ndarray,
                   structure: ArxStructure = ArxStructure()) -> float:
    """Free-run fit ``1 − ‖y − ŷ_sim‖/‖y − mean(y)‖`` (1 = perfect, ≤ 0 = no better than the
    mean), the MATLAB ``compare`` figure; non-finite simulations give −inf."""
    y = np.asarray(y, dtype=float)
    with np.errstate(all='ignore'):
        sim = simulate(theta, u, y, structure)
    if not np.all(np.isfinite(sim)):
        return float('-inf')
    spread = np.linalg.norm(y - y.mean())
    if spread == 0:
        return float('-inf')
    return float(1.0 - np.linalg.norm(y - sim) / spread)


def effective_current(u: np.ndarray, dead_zone: float | np.ndarray) -> np.ndarray:
    """The valve current beyond the dead zone, ``sign(u)·max(|u| − dz, 0)`` (A).

    Identify on it when the valve command carries dead-zone compensation (method
    proposed_dz): the model then has the gain per ampere beyond the dead zone, the unit of
    ``velocity_gain`` (the controller scales it to its own demand,
    ``methods.demand_gain_factor``). Not D(i) of ``deadzone.py``, which is further divided
    by (1 − w/I_r). ``dead_zone`` (A) per column or scalar.
    """
    u = np.asarray(u, dtype=float)
    dz = np.asarray(dead_zone, dtype=float)
    if np.any(dz < 0) or not np.all(np.isfinite(dz)):
        raise ValueError(f'dead zone must be finite and >= 0, got {dead_zone}')
    return np.sign(u) * np.maximum(np.abs(u) - dz, 0.0)


# --- closed-loop identification of the velocity gain and the structure ------------------------
#
# The controllers adapt one figure, the velocity gain K (m/s per ampere beyond the dead zone,
# ``methods.adopt_identified`` 'gain' mode). A recursive ARX fit on closed-loop lift data does
# not deliver it on a plant it was not tuned on: the valve current varies by ~0.03 mA around
# its operating point, driven by the feedback of the sensor noise (so regressor and equation
# error correlate), the dead zone sits in the data as a nonlinearity, and the structure
# (delay 1, third order) is wrong once the valve has a transport delay. What follows instead:
#
# * Gain: an instrumental-variable estimate with the reference as instrument. Samples count
#   while the reference moves at a constant speed |ṙ| ≥ min_speed for at least ``settle`` s
#   and the current is beyond the dead zone of the motion's direction by ``margin`` (so the
#   dead zone never enters the fit). With one speed in the data the instrument is z = 1 and
#   K̂ = Σ Δy / (dt Σ ue); ``ue`` is the current beyond the (commissioned) dead zone, and an
#   error δ in that width biases K̂ by δ/mean(ue). Once the steady samples hold speeds that
#   differ (relative spread ≥ ``speed_spread``) the instruments are z = [1, ṙ] and the model
#   v = K ue + c: K̂ = cov(ṙ, v)/cov(ṙ, ue), where the offset c takes up any error of the
#   dead-zone width (and a leakage flow), so the gain no longer depends on it. Either way z
#   depends on the reference only, not on the sensor noise that the loop feeds back into
#   the current, so the estimate is consistent in closed loop: the noise enters the sums
#   as zero-mean terms, never as a product with itself.
# * Structure: over the last ``search_window`` samples, velocity ARX models
#   v(k) = Σ_{i≤na} c_i v(k−i) + b ue(k−d) + c0 for na = 0..max_order, d = 1..max_delay are
#   fitted by least squares on the same dead-zone-free samples and the one with the smallest
#   BIC = n ln σ̂² + p ln n is reported (delay and order of the identified model).

@dataclass(frozen=True)
class MotionGainConfig:
    """Settings of :class:`MotionGainEstimator` (SI units; counts in samples).

    sample_period: s. min_speed: reference speed that counts as motion (m/s). settle: time at
    a constant reference speed before samples count (s; the acceleration transient and the
    lag of the loop are left out). margin: current beyond the dead zone a sample needs (A).
    memory: time constant of the exponential forgetting of the sums (s of data). min_samples:
    steady samples (weighted) before a gain is reported. min_current: excitation check, the
    mean effective current below which the ratio is not formed (A). search_window,
    max_delay, max_order: the structure search. speed_spread: relative spread std(ṙ)/|mean ṙ|
    of the steady samples from which the two-instrument estimate (dead-zone free) is used.
    """

    sample_period: float = 0.01
    min_speed: float = 1.0e-3
    settle: float = 1.0
    margin: float = 1.0e-4
    memory: float = 30.0
    min_samples: int = 300
    min_current: float = 1.0e-4
    search_window: int = 1500
    max_delay: int = 15
    max_order: int = 2
    speed_spread: float = 0.2

    def __post_init__(self) -> None:
        positive = ('sample_period', 'min_speed', 'memory', 'min_current', 'speed_spread')
        for name in positive:
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f'{name} must be finite and > 0, got {getattr(self, name)}')
        if not (self.settle >= 0 and self.margin >= 0):
            raise ValueError('settle and margin must be >= 0')
        if not (self.min_samples >= 1 and self.search_window >= 20 and 1 <= self.max_delay <= 50
                and 0 <= self.max_order <= 4):
            raise ValueError('min_samples >= 1, search_window >= 20, max_delay in 1..50, '
                             'max_order in 0..4')


@dataclass(frozen=True)
class StructureChoice:
    """The structure search's answer: output lags ``order``, input delay ``delay`` (samples),
    the velocity gain of that model ``gain`` (m/(s·A)), the samples used, and the BIC."""

    order: int
    delay: int
    gain: float
    samples: int
    bic: float


def select_structure(v: np.ndarray, ue: np.ndarray, usable: np.ndarray, max_delay: int,
                     max_order: int) -> StructureChoice | None:
    """Smallest-BIC velocity ARX model over d = 1..max_delay, na = 0..max_order.

    ``v[k]`` velocity (m/s) reached at sample k, ``ue[k]`` current beyond the dead zone (A)
    applied from k to k+1, ``usable[k]`` whether sample k's current is beyond the dead zone
    (a regressor row needs its input tap usable). Returns None without 20 usable rows.
    """
    v, ue, usable = np.asarray(v, float), np.asarray(ue, float), np.asarray(usable, bool)
    best = None
    start = max_delay + max_order
    k = np.arange(start, v.size)
    for delay in range(1, max_delay + 1):
        rows = k[usable[k - delay]]
        if rows.size < 20:
            continue
        for order in range(max_order + 1):
            X = np.column_stack([ue[rows - delay]] + [v[rows - i] for i in range(1, order + 1)]
                                + [np.ones(rows.size)])
            theta, *_ = np.linalg.lstsq(X, v[rows], rcond=None)
            residual = v[rows] - X @ theta
            s2 = float(residual @ residual) / rows.size
            if not s2 > 0:
                continue
            bic = rows.size * math.log(s2) + X.shape[1] * math.log(rows.size)
            pole_sum = float(np.sum(theta[1:1 + order]))
            gain = float(theta[0] / (1.0 - pole_sum)) if abs(1.0 - pole_sum) > 1e-6 else math.nan
            if best is None or bic < best.bic:
                best = StructureChoice(order, delay, gain, int(rows.size), bic)
    return best


class MotionGainEstimator:
    """One cylinder's velocity gain per direction (extend = +, retract = −) from closed-loop
    data, with the reference as instrument (see the section comment above)."""

    DIRECTIONS = ('extend', 'retract')

    def __init__(self, config: MotionGainConfig, dead_zone: tuple[float, float]) -> None:
        self.config = config
        self.set_dead_zone(dead_zone)
        self._forget = math.exp(-config.sample_period / config.memory)
        # per direction [n, Σ ue, Σ v, Σ ṙ, Σ ṙ ue, Σ ṙ v, Σ ṙ²] (weighted), v = Δy/dt
        self._sums = {d: np.zeros(7) for d in self.DIRECTIONS}
        self._buffer: deque[tuple[float, float, bool]] = deque(maxlen=config.search_window)
        self._steady_since: float | None = None
        self._last_speed = 0.0
        self._y_prev: float | None = None
        self.samples = 0            # samples seen (never decreases)
        self.steady = 0             # samples that entered the gain sums
        self.dead_zone_samples = 0  # steady samples left out: current not beyond the dead zone

    def set_dead_zone(self, dead_zone: tuple[float, float]) -> None:
        """Dead zone (A) of the extend and the retract direction."""
        extend, retract = (float(v) for v in dead_zone)
        if not (extend >= 0 and retract >= 0 and math.isfinite(extend + retract)):
            raise ValueError(f'dead zones must be finite and >= 0, got {dead_zone}')
        self.dead_zone = (extend, retract)

    def restart(self) -> None:
        """After a gap: the next sample has no predecessor; the sums are kept."""
        self._y_prev = None
        self._steady_since = None
        self._buffer.clear()

    def effective(self, u: float) -> tuple[float, bool]:
        """(current beyond the dead zone of its direction (A), beyond it by ``margin``)."""
        width = self.dead_zone[0] if u >= 0 else self.dead_zone[1]
        beyond = abs(u) - width
        return math.copysign(max(beyond, 0.0), u), beyond > self.config.margin

    def step(self, t: float, y: float, u_prev: float, speed: float, accel: float) -> None:
        """Sample k: time t (s), output y(k) (m), input u(k−1) (A), reference speed ṙ (m/s)
        and acceleration r̈ (m/s²) at k."""
        cfg = self.config
        self.samples += 1
        moving = abs(speed) >= cfg.min_speed
        constant = abs(accel) <= 1e-9 and abs(speed - self._last_speed) <= 1e-6
        if not (moving and constant):
            self._steady_since = None
        elif self._steady_since is None:
            self._steady_since = t
        self._last_speed = speed
        ue, usable = self.effective(u_prev)
        if self._y_prev is not None:
            dy = y - self._y_prev
            self._buffer.append((dy / cfg.sample_period, ue, usable))
            steady = self._steady_since is not None and t - self._steady_since >= cfg.settle
            if steady:
                direction = 'extend' if speed > 0 else 'retract'
                if usable and (ue > 0) == (speed > 0):
                    sums = self._sums[direction]
                    v = dy / cfg.sample_period
                    sums *= self._forget
                    sums += (1.0, ue, v, speed, speed * ue, speed * v, speed * speed)
                    self.steady += 1
                else:
                    self.dead_zone_samples += 1
        self._y_prev = y

    def count(self, direction: str) -> float:
        """Weighted steady samples behind the direction's gain (≥ 0)."""
        return float(self._sums[direction][0])

    def gain(self, direction: str) -> tuple[float, str]:
        """(K̂ in m/(s·A), 'one speed' | 'speeds') or (nan, why not): the excitation check."""
        n, s_u, s_v, s_r, s_ru, s_rv, s_rr = self._sums[direction]
        cfg = self.config
        if n < cfg.min_samples:
            return math.nan, f'{n:.0f} of {cfg.min_samples} steady {direction} samples'
        if abs(s_u / n) < cfg.min_current:
            return math.nan, (f'mean current beyond the dead zone {s_u / n:.2e} A below '
                              f'{cfg.min_current:g} A (not excited)')
        mean_r = s_r / n
        spread = math.sqrt(max(s_rr / n - mean_r * mean_r, 0.0)) / abs(mean_r)
        if spread >= cfg.speed_spread:
            cov_ru, cov_rv = s_ru / n - mean_r * s_u / n, s_rv / n - mean_r * s_v / n
            if abs(cov_ru) > 0:
                return float(cov_rv / cov_ru), 'speeds'
        return float(s_v / s_u), 'one speed'

    def structure(self) -> StructureChoice | None:
        """The structure search over the recent samples (None without data)."""
        if len(self._buffer) < 20:
            return None
        data = np.asarray(self._buffer, dtype=float)     # rows [v(k), u(k−1), usable]
        return select_structure(data[:-1, 0], data[1:, 1], data[1:, 2] > 0.5,
                                self.config.max_delay, self.config.max_order)
