//! Reading a dataset in the PCN layout (see [`super::layout`]), gascn's own or the real PCN.

use std::fs;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use crate::cloud::PointCloud;
use crate::error::{Error, Result};
use crate::io::{read_point_cloud_as, Format, PcdEncoding};

use super::frame::UpAxis;
use super::layout::{
    add_model, complete_path, partial_dir, view_file, CategoryEntry, DatasetMeta, Split, ViewsFile,
    INDEX_FILE, META_FILE, VIEWS_FILE,
};

/// Reads a `PCN.json` category index.
///
/// # Errors
/// [`Error::Io`] when unreadable, [`Error::Format`] (`JSON`) when it is not the PCN schema.
pub fn read_index(path: &Path) -> Result<Vec<CategoryEntry>> {
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_slice(&bytes).map_err(|e| Error::format(path, "JSON", e.to_string()))
}

/// One object of a split: its category, model name and how many partial views it has.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Object {
    /// Index into [`Dataset::categories`].
    pub category: usize,
    /// Model name (the file stem).
    pub model: String,
    /// Number of partial views on disk (`00.pcd` … consecutive from 0).
    pub views: usize,
}

/// One split of a dataset on disk: an index of its objects, nothing loaded.
///
/// Memory is a few dozen bytes per object (PCN's 28,974 training objects take about 2 MB);
/// point clouds are read only when asked for ([`Dataset::load`], [`super::Loader`]).
#[derive(Debug, Clone)]
pub struct Dataset {
    root: PathBuf,
    split: Split,
    categories: Vec<CategoryEntry>,
    objects: Vec<Object>,
    meta: Option<DatasetMeta>,
}

/// One loaded (partial view, complete cloud) pair, in the files' frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RawSample {
    /// Category folder name.
    pub category: String,
    /// Model name.
    pub model: String,
    /// View index.
    pub view: usize,
    /// The partial view, `[N, 3]`, N varying from view to view.
    pub partial: PointCloud,
    /// The complete cloud, `[M, 3]`.
    pub complete: PointCloud,
}

impl Dataset {
    /// Opens one split of the dataset at `root`.
    ///
    /// The object list comes from `PCN.json` when present (both gascn's sets and PoinTr/GRNet
    /// copies of PCN have it), else from `<split>.list` (the original PCN archive), else from the
    /// files under `<split>/complete/`. Views are counted from the files present, so PCN's test
    /// split (one view per object) and its training split (eight) both read as they are.
    ///
    /// # Errors
    /// [`Error::Io`] when `root` or the split folder is missing; [`Error::Format`] for an
    /// unreadable index; [`Error::InvalidArgument`] when the split has no objects.
    pub fn open(root: impl Into<PathBuf>, split: Split) -> Result<Dataset> {
        let root = root.into();
        let split_dir = split.dir(&root);
        fs::metadata(&split_dir).map_err(|e| Error::io(&split_dir, e))?;
        let categories = load_categories(&root, split)?;
        let meta_path = root.join(META_FILE);
        let meta = if meta_path.is_file() {
            let bytes = fs::read(&meta_path).map_err(|e| Error::io(&meta_path, e))?;
            Some(
                serde_json::from_slice(&bytes)
                    .map_err(|e| Error::format(&meta_path, "JSON", e.to_string()))?,
            )
        } else {
            None
        };
        let pairs: Vec<(usize, &String)> = categories
            .iter()
            .enumerate()
            .flat_map(|(ci, c)| c.models(split).iter().map(move |m| (ci, m)))
            .collect();
        let objects: Vec<Object> = pairs
            .par_iter()
            .map(|&(ci, model)| {
                let dir = partial_dir(&root, split, &categories[ci].taxonomy_id, model);
                Object {
                    category: ci,
                    model: model.clone(),
                    views: count_views(&dir),
                }
            })
            .collect();
        if objects.is_empty() {
            return Err(Error::invalid(
                "split",
                format!("{} has no objects in split `{split}`", root.display()),
            ));
        }
        Ok(Dataset {
            root,
            split,
            categories,
            objects,
            meta,
        })
    }

    /// The dataset folder.
    #[must_use]
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The split this index covers.
    #[must_use]
    pub fn split(&self) -> Split {
        self.split
    }

    /// Categories (all of the index, including ones with no objects in this split).
    #[must_use]
    pub fn categories(&self) -> &[CategoryEntry] {
        &self.categories
    }

    /// Objects of this split, in index order (category, then model).
    #[must_use]
    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Number of objects.
    #[must_use]
    pub fn len(&self) -> usize {
        self.objects.len()
    }

    /// Whether the split is empty (never true for an opened dataset).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// `dataset.json`, for sets gascn made; `None` for the real PCN.
    #[must_use]
    pub fn meta(&self) -> Option<&DatasetMeta> {
        self.meta.as_ref()
    }

    /// The up axis: from `dataset.json`, else PCN's `y`.
    #[must_use]
    pub fn up(&self) -> UpAxis {
        self.meta.as_ref().map_or(UpAxis::Y, |m| m.up)
    }

    /// The category folder name of object `i`.
    ///
    /// # Panics
    /// When `i >= self.len()`.
    #[must_use]
    pub fn category_of(&self, i: usize) -> &str {
        &self.categories[self.objects[i].category].taxonomy_id
    }

    /// Reads object `i`'s view `view` and its complete cloud.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] for an index out of range; any reader error (naming the
    /// file) for a missing or malformed file.
    pub fn load(&self, i: usize, view: usize) -> Result<RawSample> {
        let obj = self.objects.get(i).ok_or_else(|| {
            Error::invalid(
                "object",
                format!("{i} out of range for {} objects", self.len()),
            )
        })?;
        let cat = &self.categories[obj.category].taxonomy_id;
        if view >= obj.views.max(1) {
            return Err(Error::invalid(
                "view",
                format!("{cat}/{}: view {view} of {} views", obj.model, obj.views),
            ));
        }
        let pcd = Format::Pcd(PcdEncoding::Binary);
        let partial_path =
            partial_dir(&self.root, self.split, cat, &obj.model).join(view_file(view));
        let partial = read_point_cloud_as(&partial_path, pcd)?;
        let complete =
            read_point_cloud_as(complete_path(&self.root, self.split, cat, &obj.model), pcd)?;
        Ok(RawSample {
            category: cat.clone(),
            model: obj.model.clone(),
            view,
            partial,
            complete,
        })
    }

    /// Reads object `i`'s `views.json` (camera poses), `None` when the set has none (PCN).
    ///
    /// # Errors
    /// [`Error::Format`] for a malformed file.
    pub fn views_of(&self, i: usize) -> Result<Option<ViewsFile>> {
        let obj = self.objects.get(i).ok_or_else(|| {
            Error::invalid(
                "object",
                format!("{i} out of range for {} objects", self.len()),
            )
        })?;
        let cat = &self.categories[obj.category].taxonomy_id;
        let path = partial_dir(&self.root, self.split, cat, &obj.model).join(VIEWS_FILE);
        if !path.is_file() {
            return Ok(None);
        }
        let bytes = fs::read(&path).map_err(|e| Error::io(&path, e))?;
        serde_json::from_slice(&bytes)
            .map(Some)
            .map_err(|e| Error::format(&path, "JSON", e.to_string()))
    }
}

/// The category list of a split, from whichever index the dataset has.
fn load_categories(root: &Path, split: Split) -> Result<Vec<CategoryEntry>> {
    let index = root.join(INDEX_FILE);
    if index.is_file() {
        return read_index(&index);
    }
    let list = [split.name(), "valid"]
        .iter()
        .take(if split == Split::Val { 2 } else { 1 })
        .map(|n| root.join(format!("{n}.list")))
        .find(|p| p.is_file());
    let mut categories: Vec<CategoryEntry> = Vec::new();
    let mut add = |cat: &str, model: &str| add_model(&mut categories, split, cat, model);
    if let Some(list) = list {
        let text = fs::read_to_string(&list).map_err(|e| Error::io(&list, e))?;
        for (n, line) in text.lines().enumerate() {
            let line = line.trim();
            if line.is_empty() {
                continue;
            }
            let Some((cat, model)) = line.split_once('/') else {
                return Err(Error::format(
                    &list,
                    "list",
                    format!("line {}: expected `category/model`, got {line:?}", n + 1),
                ));
            };
            add(cat, model);
        }
        return Ok(categories);
    }
    // No index: every `<split>/complete/<category>/<model>.pcd`.
    let complete = split.dir(root).join("complete");
    let mut cats = sorted_entries(&complete)?;
    cats.retain(|p| p.is_dir());
    for cat_dir in cats {
        let cat = file_name(&cat_dir);
        for f in sorted_entries(&cat_dir)? {
            if f.extension().is_some_and(|e| e.eq_ignore_ascii_case("pcd")) {
                if let Some(stem) = f.file_stem() {
                    add(&cat, &stem.to_string_lossy());
                }
            }
        }
    }
    Ok(categories)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn sorted_entries(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for e in fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        out.push(e.map_err(|e| Error::io(dir, e))?.path());
    }
    out.sort();
    Ok(out)
}

/// Consecutive `00.pcd`, `01.pcd`, … present in `dir` (0 when the folder is missing; loading
/// then fails with the missing file's name).
fn count_views(dir: &Path) -> usize {
    (0..100)
        .take_while(|&i| dir.join(view_file(i)).is_file())
        .count()
}
