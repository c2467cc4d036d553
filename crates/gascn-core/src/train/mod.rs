//! Training of the completion network: the loss ([`loss`]: the paper's Eq. 16–17 Chamfer
//! objective with its form and the schedule of the fine-output weight α), the run
//! configuration ([`config`]), the optimiser ([`adam`]), the weight average ([`average`]) and the loop with its checkpoints and log ([`trainer`]).

pub mod adam;
pub mod average;
pub mod config;
pub mod log;
pub mod loss;
pub mod trainer;

pub use adam::{adam_step, zero_moments, AdamConfig};
pub use average::WeightAverage;
pub use config::{LrDecay, ModelSpec, TrainConfig};
pub use log::{read_log, EvalRecord, RunLog, StepRecord};
pub use loss::{completion_loss, AlphaSchedule, LossConfig, LossForm, LossParts};
pub use trainer::{Progress, RunFile, Summary, TrainState, Trainer};
