//! Datasets in the PCN layout: writing them, reading them (gascn's or the real PCN), and
//! streaming normalized, augmented batches for training and evaluation.
//!
//! - [`layout`]: the folder layout, `PCN.json`, `dataset.json`, `views.json`, and
//!   [`DatasetWriter`] (atomic, resumable).
//! - [`reader`]: [`Dataset::open`] indexes one split without loading clouds.
//! - [`loader`]: [`Loader`] yields [`Batch`]es — shuffled, one view per object or all views,
//!   normalized ([`FrameMode`]), augmented ([`Augment`]) and resampled to a fixed size.
//! - [`frame`]: the normalisation shared by training and inference ([`Normalization`]).

pub mod frame;
pub mod layout;
pub mod loader;
pub mod make;
pub mod reader;

pub use frame::{FrameMode, Normalization, UpAxis};
pub use layout::{
    CategoryEntry, DatasetMeta, DatasetWriter, Split, ViewRecord, ViewsFile, INDEX_FILE, META_FILE,
    VIEWS_FILE,
};
pub use loader::{resample, Augment, Batch, Batches, Loader, LoaderConfig, Sample, ViewChoice};
pub use reader::{read_index, Dataset, Object, RawSample};

#[cfg(test)]
mod tests;
