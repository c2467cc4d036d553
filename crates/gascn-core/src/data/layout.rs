//! The on-disk dataset layout: exactly PCN's, plus two small JSON files PCN readers ignore.
//!
//! ```text
//! DIR/
//!   PCN.json                              category index, PCN/GRNet/PoinTr schema
//!   dataset.json                          how gascn made the set (absent in the real PCN)
//!   train.list  val.list  test.list       `category/model` per line (as PCN ships)
//!   {train,val,test}/partial/<category>/<model>/00.pcd … 07.pcd
//!   {train,val,test}/partial/<category>/<model>/views.json   camera poses (gascn only)
//!   {train,val,test}/complete/<category>/<model>.pcd
//! ```
//!
//! Point files are PCD v0.7, `DATA binary`, fields `x y z` (float32), the header Open3D writes
//! and PCN ships. The real PCN release names the validation folder `val` (GRNet, PoinTr) or
//! `valid` (the original PCN archive); the reader accepts both.

use std::fs;
use std::path::{Path, PathBuf};

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::io::{write_atomic, write_point_cloud_as, Format, PcdEncoding};

use super::frame::UpAxis;

/// A dataset split. Objects, never views, are assigned to splits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    /// Training objects.
    Train,
    /// Validation objects.
    Val,
    /// Test objects (never seen in training).
    Test,
}

impl Split {
    /// All splits in order.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The folder (and JSON key) name: `train`, `val`, `test`.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }

    /// Parses `train`, `val` (or `valid`, `validation`) and `test`.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`split`) for anything else.
    pub fn parse(name: &str) -> Result<Split> {
        match name.trim().to_ascii_lowercase().as_str() {
            "train" => Ok(Split::Train),
            "val" | "valid" | "validation" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            _ => Err(Error::invalid(
                "split",
                format!("unknown split {name:?}; expected train, val or test"),
            )),
        }
    }

    /// The folder of this split under `root`: `val` or, when only that exists, `valid`.
    #[must_use]
    pub fn dir(self, root: &Path) -> PathBuf {
        let dir = root.join(self.name());
        if self == Split::Val && !dir.exists() && root.join("valid").exists() {
            return root.join("valid");
        }
        dir
    }
}

impl std::fmt::Display for Split {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One category of the `PCN.json` index, in the schema PCN's successors (GRNet, PoinTr) use.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct CategoryEntry {
    /// The folder name (a ShapeNet synset id such as `02691156`, or a gascn category name).
    pub taxonomy_id: String,
    /// A human name (`airplane`, `bottle`).
    pub taxonomy_name: String,
    /// Model names in the training split.
    #[serde(default)]
    pub train: Vec<String>,
    /// Model names in the validation split.
    #[serde(default)]
    pub val: Vec<String>,
    /// Model names in the test split.
    #[serde(default)]
    pub test: Vec<String>,
}

impl CategoryEntry {
    /// The model list of `split`.
    #[must_use]
    pub fn models(&self, split: Split) -> &[String] {
        match split {
            Split::Train => &self.train,
            Split::Val => &self.val,
            Split::Test => &self.test,
        }
    }

    fn models_mut(&mut self, split: Split) -> &mut Vec<String> {
        match split {
            Split::Train => &mut self.train,
            Split::Val => &mut self.val,
            Split::Test => &mut self.test,
        }
    }
}

/// Camera pose of one partial view, stored in `views.json` beside the view files.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ViewRecord {
    /// File name of the view, `00.pcd` …
    pub file: String,
    /// Camera-to-object rigid transform, row-major 4×4 (metres of the object frame); the
    /// camera frame is OpenCV's (x right, y down, z along the optical axis).
    pub camera_to_object: [[f64; 4]; 4],
    /// Points in the view.
    pub points: usize,
    /// The camera and sensor this view drew, for datasets made with per-view protocols
    /// (`make-dataset --protocol mixed`); absent for a fixed protocol.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<serde_json::Value>,
}

/// `views.json`: the poses of an object's partial views, for studies that need them (e.g.
/// registration with known ground-truth transforms).
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ViewsFile {
    /// Pinhole intrinsics `[fx, fy, cx, cy]` in pixels, and the image `[width, height]`.
    pub intrinsics: Option<([f64; 4], [u32; 2])>,
    /// One record per view, in file order.
    pub views: Vec<ViewRecord>,
}

/// `dataset.json`: how a gascn dataset was made. Absent from the real PCN dataset, where the
/// reader assumes `up = y` and that the frame is the files' own.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DatasetMeta {
    /// Layout version (1).
    pub version: u32,
    /// The up axis of every file in the set.
    pub up: UpAxis,
    /// Points per complete (ground-truth) cloud.
    pub complete_points: usize,
    /// Partial views per object.
    pub views: usize,
    /// What made it, free-form (`"procedural"`, `"meshes:/path"`).
    pub source: String,
    /// The seed of every random choice.
    pub seed: u64,
    /// Anything else the maker wants to record (sensor preset, intrinsics, counts).
    #[serde(default)]
    pub extra: serde_json::Value,
}

/// The index file name.
pub const INDEX_FILE: &str = "PCN.json";
/// The metadata file name.
pub const META_FILE: &str = "dataset.json";
/// The per-object camera-pose file name.
pub const VIEWS_FILE: &str = "views.json";

/// Path of an object's complete cloud.
#[must_use]
pub fn complete_path(root: &Path, split: Split, category: &str, model: &str) -> PathBuf {
    split
        .dir(root)
        .join("complete")
        .join(category)
        .join(format!("{model}.pcd"))
}

/// Folder of an object's partial views.
#[must_use]
pub fn partial_dir(root: &Path, split: Split, category: &str, model: &str) -> PathBuf {
    split.dir(root).join("partial").join(category).join(model)
}

/// File name of view `i` (`00.pcd`, `01.pcd`, …).
#[must_use]
pub fn view_file(i: usize) -> String {
    format!("{i:02}.pcd")
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    write_atomic(path, |w| {
        serde_json::to_writer_pretty(&mut *w, value)
            .map_err(|e| Error::io(path, std::io::Error::other(e)))?;
        use std::io::Write;
        w.write_all(b"\n").map_err(|e| Error::io(path, e))
    })
}

fn write_pcd(path: &Path, cloud: &PointCloud) -> Result<()> {
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    // PCN files carry x y z only.
    let bare = PointCloud::from_points(cloud.points.clone());
    write_point_cloud_as(path, &bare, Format::Pcd(PcdEncoding::Binary))
}

/// Writes a dataset in the PCN layout, one object at a time, so a killed job keeps every object
/// already written and a rerun can skip them ([`DatasetWriter::has_object`]).
///
/// Every file is written atomically. An object is complete once its `complete/<model>.pcd`
/// exists: it is written last, after the partial views and `views.json`.
#[derive(Debug)]
pub struct DatasetWriter {
    root: PathBuf,
    categories: Vec<CategoryEntry>,
}

impl DatasetWriter {
    /// A writer into `root` (created if missing). An existing `PCN.json` there is loaded so a
    /// resumed job extends it rather than forgetting earlier objects.
    ///
    /// # Errors
    /// [`Error::Io`] when the folder cannot be created; [`Error::Format`] for an unreadable
    /// existing index.
    pub fn create(root: impl Into<PathBuf>) -> Result<DatasetWriter> {
        let root = root.into();
        fs::create_dir_all(&root).map_err(|e| Error::io(&root, e))?;
        let index = root.join(INDEX_FILE);
        let categories = if index.exists() {
            super::reader::read_index(&index)?
        } else {
            Vec::new()
        };
        Ok(DatasetWriter { root, categories })
    }

    /// The dataset folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Whether an object was already written completely (by this or an earlier run).
    #[must_use]
    pub fn has_object(&self, split: Split, category: &str, model: &str) -> bool {
        complete_path(&self.root, split, category, model).is_file()
    }

    /// Writes one object: its partial views (`00.pcd` …), their poses when given, then its
    /// complete cloud, and records it in the index (saved by [`DatasetWriter::finish`]).
    ///
    /// `category` and `model` become folder names: they must be non-empty and free of path
    /// separators.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for bad names, an object already written under another
    /// split, no views, or a poses list of the wrong
    /// length; [`Error::Io`] when a file cannot be written.
    pub fn write_object(
        &mut self,
        split: Split,
        category: &str,
        model: &str,
        complete: &PointCloud,
        partials: &[PointCloud],
        views: Option<&ViewsFile>,
    ) -> Result<()> {
        self.write_object_files(split, category, model, complete, partials, views)?;
        self.record(split, category, model);
        Ok(())
    }

    /// [`DatasetWriter::write_object`] without recording it in the index: for writing objects
    /// from several threads, then calling [`DatasetWriter::record`] for each.
    ///
    /// # Errors
    /// As [`DatasetWriter::write_object`].
    pub fn write_object_files(
        &self,
        split: Split,
        category: &str,
        model: &str,
        complete: &PointCloud,
        partials: &[PointCloud],
        views: Option<&ViewsFile>,
    ) -> Result<()> {
        check_name("category", category)?;
        check_name("model", model)?;
        // Already written under another split (a recipe that moved it, a rerun with other
        // fractions): a second copy would put one object in two splits, a leak from training
        // into validation or test.
        if let Some(other) = Split::ALL
            .into_iter()
            .find(|&s| s != split && self.has_object(s, category, model))
        {
            return Err(Error::invalid(
                "model",
                format!(
                    "{category}/{model} is already in the {} split of {}; a dataset's splits \
                     share no objects (remove it there, or write the {} split into a new folder)",
                    other.name(),
                    self.root.display(),
                    split.name()
                ),
            ));
        }
        if partials.is_empty() {
            return Err(Error::invalid(
                "partials",
                "an object needs at least one view",
            ));
        }
        if let Some(v) = views {
            if v.views.len() != partials.len() {
                return Err(Error::invalid(
                    "views",
                    format!("{} poses for {} views", v.views.len(), partials.len()),
                ));
            }
        }
        let dir = partial_dir(&self.root, split, category, model);
        for (i, p) in partials.iter().enumerate() {
            write_pcd(&dir.join(view_file(i)), p)?;
        }
        if let Some(v) = views {
            write_json(&dir.join(VIEWS_FILE), v)?;
        }
        // Last: its presence marks the object complete.
        write_pcd(&complete_path(&self.root, split, category, model), complete)
    }

    /// Adds an object to the index without writing files (for objects a resumed run skipped).
    pub fn record(&mut self, split: Split, category: &str, model: &str) {
        add_model(&mut self.categories, split, category, model);
    }

    /// Saves the index (`PCN.json`, sorted), the `*.list` files and `dataset.json`, atomically.
    ///
    /// # Errors
    /// [`Error::Io`] when a file cannot be written.
    pub fn finish(mut self, meta: &DatasetMeta) -> Result<Vec<CategoryEntry>> {
        self.categories
            .sort_by(|a, b| a.taxonomy_id.cmp(&b.taxonomy_id));
        for c in &mut self.categories {
            for s in Split::ALL {
                c.models_mut(s).sort();
            }
        }
        write_json(&self.root.join(INDEX_FILE), &self.categories)?;
        for s in Split::ALL {
            let mut text = String::new();
            for c in &self.categories {
                for m in c.models(s) {
                    text.push_str(&format!("{}/{m}\n", c.taxonomy_id));
                }
            }
            let path = self.root.join(format!("{}.list", s.name()));
            write_atomic(&path, |w| {
                use std::io::Write;
                w.write_all(text.as_bytes())
                    .map_err(|e| Error::io(&path, e))
            })?;
        }
        write_json(&self.root.join(META_FILE), meta)?;
        Ok(self.categories)
    }
}

/// Adds `model` to `category`'s list for `split` (creating the category, named after its
/// folder, when new); a model already listed is not added twice.
pub(crate) fn add_model(
    categories: &mut Vec<CategoryEntry>,
    split: Split,
    category: &str,
    model: &str,
) {
    let pos = match categories.iter().position(|c| c.taxonomy_id == category) {
        Some(p) => p,
        None => {
            categories.push(CategoryEntry {
                taxonomy_id: category.to_owned(),
                taxonomy_name: category.to_owned(),
                ..CategoryEntry::default()
            });
            categories.len() - 1
        }
    };
    let list = categories[pos].models_mut(split);
    if !list.iter().any(|m| m == model) {
        list.push(model.to_owned());
    }
}

fn check_name(what: &'static str, name: &str) -> Result<()> {
    let bad = name.is_empty() || name == "." || name == ".." || name.contains(['/', '\\', '\0']);
    if bad {
        return Err(Error::invalid(
            what,
            format!("{name:?} cannot be used as a folder name"),
        ));
    }
    Ok(())
}
