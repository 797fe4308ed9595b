//! Identification of composite noise models per axis: the exact maximum-likelihood fit, the
//! grid around it, the bank run ([`mmae_core::bank::composite`]), the posterior per parameter, the evidence
//! ln Z, model selection by evidence, and the check of the model's Allan deviation against the data's.
//!
//! **Grid choice.** ML fit first (Nelder-Mead in ln theta from a few starts, the observed information by
//! central differences); then per parameter ln theta_ML +- k CRB sigmas (k = [`K_SIGMA`], at least
//! +-0.01 decade, clipped to the prior; +-3 decades where the CRB is not finite), [`default_points`] per
//! parameter. After each bank run, up to [`MAX_RUNS`] runs in all: a side whose marginal posterior still
//! carries mass at the grid's edge (more than [`EDGE`] of the peak) is widened by the range's width, up
//! to the prior's bound; a parameter whose posterior is narrower than three grid steps while the range
//! spans more than +-6 of its posterior sigmas is re-centred at +-(k + 1/2) posterior sigmas. A
//! parameter whose posterior still runs into a prior bound is "not identified from this record", with
//! the one-sided 95 % bound the data do give. What the last run leaves unresolved is reported
//! ([`ModelFit::unresolved`]): a posterior still cut at a grid edge inside the prior when the run budget
//! is spent, or under three grid steps (its central 95 %, 3.92 sigma, below 3 steps: [`RESOLVED`]),
//! which with 13 or fewer points per parameter (every 5-parameter model) the narrowing rule cannot
//! mend. Known limit: on correlated, long-tailed posteriors (a random walk against a slow Gauss-Markov
//! term on a short record) the ranking pass's coarse grids often end so; ARCHITECTURE.md says what a
//! refinement until resolved did instead (it oscillated between widening and narrowing).
//!
//! **Evidence.** Every parameter has a log-uniform prior on a fixed range ([`mmae_core::model::composite`]), so
//! each grid cell (spacing h_d in ln theta_d) carries prior mass prod_d h_d / W_d (W_d the prior's width
//! in ln) and ln Z = ln sum_i L_i + sum_d ln(h_d / W_d): the rectangle rule of the marginal likelihood
//! (the log-sum-exp the posterior needs anyway). Accurate when the grid spacing is below the posterior's
//! width (by Poisson summation the rule's error on a Gaussian of sigma = h is e^(-2 pi^2) ~ 3e-9) and the
//! grid holds the posterior mass; both are what the grid choice ensures.
//!
//! **Selection.** Models are ranked by ln Z (posterior model probabilities with equal prior). Since
//! Z <= max L (the prior integrates to 1), a model whose maximum likelihood lies below the best ln Z
//! found so far cannot win; its bank is skipped and its probability reported as a bound. The paper's
//! model (`wn+rw`) is always run, for the comparison of its Allan deviation. A ranking grid that ends
//! with something unresolved gives only a coarse quadrature of ln Z (measured up to 6 nats high on
//! wn+gm+gm), so before the choice every such candidate within 2 ln 20 of the best is run again at the
//! final budget ([`RANK_SLACK`]) and the choice is made on those values. That contender pass is capped
//! at [`GRID_BUDGET`] hypotheses whatever the user's points per parameter (which are for the chosen
//! model's posterior: 10 points on a six-parameter contender would be 1e6 hypotheses).

pub mod allan_check;
pub mod axes;
pub mod choice;
pub mod evidence;
pub mod figures;
pub mod grid;
pub mod lattice;
pub mod ml;
pub mod options;
pub mod posterior;
pub mod report;
pub mod rotated;
pub mod screen;
pub mod stationarity;
#[cfg(test)]
mod tests;

pub use allan_check::{allan_check, AllanCheck, Prediction, ALLAN_CHECK_S};
pub use axes::{check_segments, run_axes, segment_count, AxisModels};
pub use choice::{fit_model, select, stepping_stones, Candidate, Selection};
pub use figures::{figure_files, figures};
pub use ml::{axis_readings, ml_fit, ml_fit_from, ml_polish, ml_polish_theta, nested_start, spectral_peak, starts, MlFit};
pub use options::{check_points, composite_theta, default_points, parse_axes, ModelChoice, Options};
pub use options::{EDGE, GRID_BUDGET, K_SIGMA, MAX_RUNS, RANK_BUDGET, RANK_SLACK, RESOLVED, STRONG_EVIDENCE};
pub use posterior::{EarlierPass, Identified, ModelFit, ParamPosterior};
pub use report::{fit_json, json_axes, param_words, rows, warnings};
pub use rotated::{rotated_points, ML_INSIDE};
