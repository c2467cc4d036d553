//! Training of the completion network. So far only the loss ([`loss`]): the paper's Eq. 16–17
//! Chamfer objective with its form (L1 / L2) and the schedule of the fine-output weight α.

pub mod log;
pub mod loss;

pub use loss::{completion_loss, AlphaSchedule, LossConfig, LossForm, LossParts};
