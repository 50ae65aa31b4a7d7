//! The portable kernel: the per-lane arithmetic of every kernel, in stable Rust loops the compiler
//! vectorises for the baseline target, with separate multiplies and adds (without the FMA feature
//! `f32::mul_add` would call libm).

use super::{block_correlations, prefetch_norms, update_best, NextBlock, Pass, Roots};
use super::{sqrt_max, sqrt_max_half};
use crate::solve::patch_sparse::BK;

impl Pass<'_> {
    /// One sweep with the portable kernel.
    pub(crate) fn run_scalar<const FIRST: bool>(
        &self,
        best: &mut [(f32, u32)],
        invn: &mut [f32],
        roots: Roots<'_>,
    ) {
        pass_body!(self, best, invn, roots, false, FIRST, BK)
    }
}
