//! Quality of observability under missed measurements (paper Remark 2, eq. obs_quality).
//!
//! Per axis the filter is the 2-state system F_k = [[1, T_s], [0, 1]], C_k = diag(β̄_k, 1).
//! With Φ(k, 0) = [[1, τ_k], [0, 1]], τ_k = Σ_{j<k} T_s,j the elapsed time,
//! Φᵀ C_kᵀ C_k Φ = [[β̄_k, β̄_k τ_k], [β̄_k τ_k, β̄_k τ_k² + 1]], whose trace is β̄_k (1 + τ_k²) + 1.
//! So Tr W_AD\[n\] = Σ_{k<n} (β̄_k (1 + τ_k²) + 1) and Tr W_SD\[n\] = Σ_{k<n} (2 + τ_k²), updated in
//! O(1) per step from the actual T_s of every step.

/// Online ratio Tr(W_AD\[n\]) / Tr(W_SD\[n\]) of eq. obs_quality.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ObservabilityQuality {
    trace_ad: f64,
    trace_sd: f64,
    elapsed: f64,
    steps: u64,
}

impl ObservabilityQuality {
    /// A fresh accumulator (n = 0).
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds step k. `dt` is T_s from step k−1 to k (ignored at k = 0, where τ_0 = 0);
    /// `measured` is β̄_k. Non-finite or negative `dt` counts as 0 so the ratio stays defined.
    pub fn step(&mut self, dt: f64, measured: bool) -> f64 {
        if self.steps > 0 && dt.is_finite() && dt > 0.0 {
            self.elapsed += dt;
        }
        let tau2 = self.elapsed * self.elapsed;
        let beta_bar = if measured { 1.0 } else { 0.0 };
        self.trace_ad += beta_bar * (1.0 + tau2) + 1.0;
        self.trace_sd += 2.0 + tau2;
        self.steps += 1;
        self.ratio()
    }

    /// The current ratio, in [0, 1]; 1 before any step (nothing has been missed).
    pub fn ratio(&self) -> f64 {
        if self.trace_sd > 0.0 { (self.trace_ad / self.trace_sd).clamp(0.0, 1.0) } else { 1.0 }
    }

    /// Number of steps n.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// τ_{n−1}, the elapsed time at the last step, s.
    pub fn elapsed(&self) -> f64 {
        self.elapsed
    }

    /// Tr W_SD\[n\].
    pub fn trace_sd(&self) -> f64 {
        self.trace_sd
    }

    /// The paper's approximate lower bound 1 / (2 + T_s² n(2n+1)/6) for a constant T_s.
    pub fn lower_bound(n: u64, ts: f64) -> f64 {
        let n = n as f64;
        1.0 / (2.0 + ts * ts * n * (2.0 * n + 1.0) / 6.0)
    }
}
