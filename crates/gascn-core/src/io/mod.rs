//! Point-cloud files: PLY, PCD, NPY and XYZ text, with typed errors that name the file.
//!
//! - [`read_point_cloud`] picks the format from the extension and the encoding (ASCII, binary,
//!   compressed) from the file itself; [`read_point_cloud_as`] forces the format.
//! - [`write_point_cloud`] / [`write_point_cloud_as`] write atomically through [`write_atomic`]:
//!   a crash or an error never leaves a half-written file at the target path.
//! - [`read_point_cloud_bytes`] reads from memory (the fuzz targets use it).
//!
//! Every reader checks what a header claims (point counts, sizes) against the bytes actually
//! there before allocating, never panics on malformed input, and rejects clouds with no points
//! ([`Error::EmptyCloud`]) or a NaN/infinite coordinate ([`Error::NonFinite`]). Normals are
//! passed through as stored (PCL writes NaN normals for points it could not estimate).
//!
//! What each format carries when written:
//!
//! | format | points | normals | colours |
//! | --- | --- | --- | --- |
//! | PLY | float x, y, z (double when float64) | float nx, ny, nz | uchar red, green, blue |
//! | PCD | F4 x y z (F8 when float64) | F4 normal_x normal_y normal_z | packed `rgb` (F4, PCL style) |
//! | NPY | float32 `[N, 3]` (float64 when float64) | dropped | dropped |
//! | XYZ | `x y z` | `x y z nx ny nz` | dropped |
//!
//! **Precision.** A cloud is *float64* when its file stores float64 coordinates: PLY
//! `double`/`float64` x, y or z, PCD `SIZE 8 TYPE F` x, y or z, an NPY `<f8`/`>f8` array, or XYZ
//! text with a coordinate whose float32 value prints differently (more digits than float32
//! holds, e.g. `512345.678`). Readers then keep the exact positions in
//! [`PointCloud::points_f64`] beside the float32 `points`, and writers store float64
//! coordinates (double, F8, `<f8`; in text, the shortest decimal that reads back exactly) for such a cloud, so float64 in means
//! float64 out and coordinates far from the origin (1e6 m, UTM-like) keep their digits.
//! Normals are always float32 (unit vectors lose nothing).
//!
//! ```
//! use gascn_core::io::{read_point_cloud, write_point_cloud};
//! use gascn_core::PointCloud;
//!
//! let dir = tempfile::tempdir()?;
//! let path = dir.path().join("cloud.pcd");
//! let cloud = PointCloud::from_points(vec![[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]]);
//! write_point_cloud(&path, &cloud)?;
//! assert_eq!(read_point_cloud(&path)?, cloud);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

use std::fs::{self, File, OpenOptions};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use crate::cloud::{round_points, validate, PointCloud};
use crate::error::{Error, Result};

mod lzf;
mod npy;
mod pcd;
pub(crate) mod ply;
pub(crate) mod scalar;
mod xyz;

/// How a PLY file stores its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyEncoding {
    /// `format ascii 1.0`: one element per text line.
    Ascii,
    /// `format binary_little_endian 1.0` (the default when writing).
    BinaryLittleEndian,
    /// `format binary_big_endian 1.0`.
    BinaryBigEndian,
}

/// How a PCD file stores its data (the header's `DATA` line).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PcdEncoding {
    /// `DATA ascii`: one point per text line.
    Ascii,
    /// `DATA binary`: little-endian point records, one after another (the default when writing).
    Binary,
    /// `DATA binary_compressed`: LZF-compressed, field-major (all x, then all y, ...).
    BinaryCompressed,
}

/// A point-cloud file format. For reading, only the variant matters: the encoding is taken from
/// the file itself.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    /// Stanford PLY (`.ply`); meshes read as their vertices.
    Ply(PlyEncoding),
    /// PCL's Point Cloud Data v0.7 (`.pcd`), as used by the PCN dataset.
    Pcd(PcdEncoding),
    /// A NumPy `.npy` array of shape `[N, 3]`, float32 or float64.
    Npy,
    /// Text, one point per line: `x y z` or `x y z nx ny nz` (`.xyz`, `.txt`, `.pts`).
    Xyz,
}

/// The names [`Format::parse`] accepts, in the order they are listed in messages.
const FORMAT_NAMES: &str =
    "ply, ply-ascii, ply-le, ply-be, pcd, pcd-ascii, pcd-binary, pcd-compressed, npy, xyz";

impl Format {
    /// The format a path's extension names (case-insensitive): `.ply` (binary little-endian when
    /// writing), `.pcd` (binary when writing), `.npy`, and `.xyz`/`.txt`/`.pts`.
    ///
    /// # Errors
    /// [`Error::Unsupported`] naming the extension when it is missing or unknown.
    ///
    /// ```
    /// use gascn_core::io::{Format, PlyEncoding};
    /// use std::path::Path;
    ///
    /// let f = Format::from_path(Path::new("bunny.PLY")).unwrap();
    /// assert_eq!(f, Format::Ply(PlyEncoding::BinaryLittleEndian));
    /// assert!(Format::from_path(Path::new("bunny.obj")).is_err());
    /// ```
    pub fn from_path(path: &Path) -> Result<Format> {
        let ext = path
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("ply") => Ok(Format::Ply(PlyEncoding::BinaryLittleEndian)),
            Some("pcd") => Ok(Format::Pcd(PcdEncoding::Binary)),
            Some("npy") => Ok(Format::Npy),
            Some("xyz" | "txt" | "pts") => Ok(Format::Xyz),
            Some(other) => Err(Error::Unsupported {
                path: path.to_owned(),
                what: format!(
                    "file extension `.{other}` (expected .ply, .pcd, .npy, .xyz, .txt or .pts)"
                ),
            }),
            None => Err(Error::Unsupported {
                path: path.to_owned(),
                what: "a file without an extension (expected .ply, .pcd, .npy, .xyz, .txt or \
                       .pts, or name the format explicitly)"
                    .to_owned(),
            }),
        }
    }

    /// Parses a format name as the CLI's `--format` takes it: `ply` (= `ply-le`), `ply-ascii`,
    /// `ply-le`, `ply-be`, `pcd` (= `pcd-binary`), `pcd-ascii`, `pcd-binary`, `pcd-compressed`,
    /// `npy`, `xyz`. Case and surrounding whitespace are ignored.
    ///
    /// # Errors
    /// [`Error::InvalidArgument`] (`format`) listing the accepted names.
    ///
    /// ```
    /// use gascn_core::io::{Format, PcdEncoding};
    ///
    /// let f = Format::parse("pcd-compressed").unwrap();
    /// assert_eq!(f, Format::Pcd(PcdEncoding::BinaryCompressed));
    /// assert_eq!(Format::parse(f.name()).unwrap(), f);
    /// ```
    pub fn parse(name: &str) -> Result<Format> {
        let lower = name.trim().to_ascii_lowercase();
        Ok(match lower.as_str() {
            "ply" | "ply-le" => Format::Ply(PlyEncoding::BinaryLittleEndian),
            "ply-ascii" => Format::Ply(PlyEncoding::Ascii),
            "ply-be" => Format::Ply(PlyEncoding::BinaryBigEndian),
            "pcd" | "pcd-binary" => Format::Pcd(PcdEncoding::Binary),
            "pcd-ascii" => Format::Pcd(PcdEncoding::Ascii),
            "pcd-compressed" => Format::Pcd(PcdEncoding::BinaryCompressed),
            "npy" => Format::Npy,
            "xyz" => Format::Xyz,
            _ => {
                return Err(Error::invalid(
                    "format",
                    format!("unknown format {name:?}; expected one of {FORMAT_NAMES}"),
                ))
            }
        })
    }

    /// The canonical name of this format and encoding; [`Format::parse`] maps it back.
    #[must_use]
    pub fn name(&self) -> &'static str {
        match self {
            Format::Ply(PlyEncoding::Ascii) => "ply-ascii",
            Format::Ply(PlyEncoding::BinaryLittleEndian) => "ply-le",
            Format::Ply(PlyEncoding::BinaryBigEndian) => "ply-be",
            Format::Pcd(PcdEncoding::Ascii) => "pcd-ascii",
            Format::Pcd(PcdEncoding::Binary) => "pcd-binary",
            Format::Pcd(PcdEncoding::BinaryCompressed) => "pcd-compressed",
            Format::Npy => "npy",
            Format::Xyz => "xyz",
        }
    }
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Reads a point cloud, choosing the format from the extension (see [`Format::from_path`]) and
/// the encoding from the file's own header.
///
/// # Errors
/// [`Error::Io`] when the file cannot be read; [`Error::Format`], [`Error::Unsupported`],
/// [`Error::EmptyCloud`] or [`Error::NonFinite`] for content that is not a usable cloud. Every
/// error names the path.
pub fn read_point_cloud(path: impl AsRef<Path>) -> Result<PointCloud> {
    let path = path.as_ref();
    read_point_cloud_as(path, Format::from_path(path)?)
}

/// Reads a point cloud in the given format, whatever the extension. The encoding inside
/// `format` is ignored: the file's header says how the data is stored.
///
/// # Errors
/// As [`read_point_cloud`].
pub fn read_point_cloud_as(path: impl AsRef<Path>, format: Format) -> Result<PointCloud> {
    let path = path.as_ref();
    let bytes = fs::read(path).map_err(|e| Error::io(path, e))?;
    read_point_cloud_bytes(&bytes, format, path)
}

/// Reads a point cloud from the bytes of a file in `format`; `name` is used only in error
/// messages (and as the `what`/`path` of the errors).
///
/// # Errors
/// As [`read_point_cloud`], except that there is no I/O.
pub fn read_point_cloud_bytes(bytes: &[u8], format: Format, name: &Path) -> Result<PointCloud> {
    let cloud = match format {
        Format::Ply(_) => ply::read(bytes, name)?,
        Format::Pcd(_) => pcd::read(bytes, name)?,
        Format::Npy => npy::read(bytes, name)?,
        Format::Xyz => xyz::read(bytes, name)?,
    };
    debug_assert!(cloud
        .normals
        .as_ref()
        .is_none_or(|n| n.len() == cloud.len()));
    debug_assert!(cloud.colors.as_ref().is_none_or(|c| c.len() == cloud.len()));
    validate(&cloud.points, &name.display().to_string())?;
    Ok(cloud)
}

/// Writes a point cloud in the format the extension names (PLY binary little-endian, PCD
/// binary, NPY, XYZ), atomically.
///
/// # Errors
/// [`Error::Unsupported`] for an unknown extension; see [`write_point_cloud_as`].
pub fn write_point_cloud(path: impl AsRef<Path>, cloud: &PointCloud) -> Result<()> {
    let path = path.as_ref();
    write_point_cloud_as(path, cloud, Format::from_path(path)?)
}

/// Writes a point cloud in `format`, atomically (see [`write_atomic`]). Normals and colours
/// are written where the format can hold them (see the [module docs](self)) and dropped
/// otherwise.
///
/// # Errors
/// Nothing is written, and the target is left as it was, when the cloud is empty
/// ([`Error::EmptyCloud`]), has a non-finite coordinate or normal ([`Error::NonFinite`],
/// [`Error::InvalidArgument`]), attributes whose length differs from the point count
/// ([`Error::InvalidArgument`]), or when the OS refuses the write ([`Error::Io`]).
pub fn write_point_cloud_as(
    path: impl AsRef<Path>,
    cloud: &PointCloud,
    format: Format,
) -> Result<()> {
    let path = path.as_ref();
    check_writable(cloud, path)?;
    write_atomic(path, |w| match format {
        Format::Ply(encoding) => ply::write(w, cloud, encoding, path),
        Format::Pcd(encoding) => pcd::write(w, cloud, encoding, path),
        Format::Npy => npy::write(w, cloud, path),
        Format::Xyz => xyz::write(w, cloud, path),
    })
}

/// Checks everything a writer relies on before any byte is written.
fn check_writable(cloud: &PointCloud, path: &Path) -> Result<()> {
    validate(&cloud.points, &path.display().to_string())?;
    let n = cloud.len();
    if let Some(exact) = &cloud.points_f64 {
        // A cloud whose `points` were moved without its `points_f64` would write the old
        // positions: refuse rather than write a silently wrong file.
        let stale = if exact.len() == n {
            exact
                .iter()
                .zip(&cloud.points)
                .position(|(e, p)| round_points(std::slice::from_ref(e))[0] != *p)
        } else {
            Some(exact.len().min(n))
        };
        if let Some(i) = stale {
            return Err(Error::invalid(
                "points_f64",
                format!(
                    "{} float64 positions for {n} points, disagreeing from point {i} on; \
                     set both with PointCloud::set_points or set_points_f64",
                    exact.len()
                ),
            ));
        }
    }
    if let Some(normals) = &cloud.normals {
        if normals.len() != n {
            return Err(Error::invalid(
                "normals",
                format!("{} normals for {n} points", normals.len()),
            ));
        }
        // Text formats cannot be read back with NaN (PLY's grammar has no `nan`), so no format
        // gets them.
        if let Some(i) = normals
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(Error::invalid(
                "normals",
                format!("normal {i} is not finite ({:?})", normals[i]),
            ));
        }
    }
    if let Some(colors) = &cloud.colors {
        if colors.len() != n {
            return Err(Error::invalid(
                "colors",
                format!("{} colours for {n} points", colors.len()),
            ));
        }
    }
    Ok(())
}

/// Distinguishes temporary files of concurrent writes from one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// Removes the temporary file unless the write completed (also on a panic in the callback).
struct TempFile {
    path: PathBuf,
    keep: bool,
}

impl Drop for TempFile {
    fn drop(&mut self) {
        if !self.keep {
            let _ = fs::remove_file(&self.path);
        }
    }
}

/// Writes a file atomically: `f` writes into a temporary file in the same directory
/// (`.NAME.tmp-PID-N`), which is flushed, fsynced and then renamed over `path`. When `f` or any
/// step fails, the temporary file is removed and `path` is left untouched. A process killed in
/// the middle leaves its temporary file behind; [`remove_stale_temps`] clears it on the next
/// run.
///
/// I/O errors are reported against `path`. `f` should do the same for its own errors.
///
/// # Errors
/// [`Error::InvalidArgument`] when `path` has no file name; [`Error::Io`] when the OS refuses;
/// whatever `f` returns.
///
/// ```
/// use gascn_core::io::write_atomic;
/// use std::io::Write;
///
/// let dir = tempfile::tempdir()?;
/// let path = dir.path().join("notes.txt");
/// write_atomic(&path, |w| w.write_all(b"hello").map_err(|e| gascn_core::Error::io(&path, e)))?;
/// assert_eq!(std::fs::read(&path)?, b"hello");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub fn write_atomic(path: &Path, f: impl FnOnce(&mut BufWriter<File>) -> Result<()>) -> Result<()> {
    let file_name = path.file_name().ok_or_else(|| {
        Error::invalid("path", format!("{} does not name a file", path.display()))
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    // `create_new` never reuses a file; a name left by a crashed process with a recycled PID
    // just moves on to the next number.
    let mut attempts = 0;
    let (file, tmp_path) = loop {
        let n = TEMP_COUNTER.fetch_add(1, Ordering::Relaxed);
        let mut tmp_name = std::ffi::OsString::from(".");
        tmp_name.push(file_name);
        tmp_name.push(format!(".tmp-{}-{n}", std::process::id()));
        let tmp_path = dir.join(tmp_name);
        match OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp_path)
        {
            Ok(file) => break (file, tmp_path),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists && attempts < 100 => {
                attempts += 1;
            }
            Err(e) => return Err(Error::io(path, e)),
        }
    };
    let mut tmp = TempFile {
        path: tmp_path,
        keep: false,
    };
    let mut writer = BufWriter::new(file);
    f(&mut writer)?;
    writer.flush().map_err(|e| Error::io(path, e))?;
    let file = writer
        .into_inner()
        .map_err(|e| Error::io(path, e.into_error()))?;
    file.sync_all().map_err(|e| Error::io(path, e))?;
    drop(file);
    crate::test_hook::stall(
        || format!("write:{}", file_name.to_string_lossy()),
        None,
        || {
            std::thread::sleep(std::time::Duration::from_millis(1));
            Ok::<(), Error>(())
        },
    )?;
    fs::rename(&tmp.path, path).map_err(|e| Error::io(path, e))?;
    tmp.keep = true;
    // Make the rename itself durable; best effort, since not every platform or filesystem
    // allows syncing a directory.
    if let Ok(d) = File::open(dir) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// The target file name and the writer's process id of a temporary file named as
/// [`write_atomic`] names them, `.NAME.tmp-PID-N` (also `.NAME.tmp-PID`, which the trainer's
/// optimiser files used to get); `None` for any other name.
///
/// ```
/// use gascn_core::io::temp_file_target;
///
/// assert_eq!(temp_file_target(".last.safetensors.tmp-4242-7"), Some(("last.safetensors", 4242)));
/// assert_eq!(temp_file_target("last.safetensors"), None);
/// assert_eq!(temp_file_target(".notes.tmp-draft"), None);
/// ```
#[must_use]
pub fn temp_file_target(name: &str) -> Option<(&str, u32)> {
    let rest = name.strip_prefix('.')?;
    let at = rest.rfind(".tmp-")?;
    let (target, tail) = (&rest[..at], &rest[at + ".tmp-".len()..]);
    let (pid, n) = tail.split_once('-').unwrap_or((tail, "0"));
    let digits = |s: &str| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit());
    if target.is_empty() || !digits(pid) || !digits(n) {
        return None;
    }
    Some((target, pid.parse().ok()?))
}

/// Whether process `pid` is alive on this machine. This process counts as alive (its own
/// writes may be in flight), and so does any PID this platform cannot check.
fn writer_alive(pid: u32) -> bool {
    if pid == std::process::id() {
        return true;
    }
    #[cfg(unix)]
    {
        let Ok(raw) = libc::pid_t::try_from(pid) else {
            // No process has such an id.
            return false;
        };
        if raw == 0 {
            // kill(0, …) would ask about this process group, not a process.
            return true;
        }
        // SAFETY: signal 0 sends nothing; kill only checks that the process exists and may be
        // signalled.
        let exists = unsafe { libc::kill(raw, 0) } == 0
            || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
        // A killed process whose parent has not reaped it yet is a zombie: it writes nothing.
        exists && !is_zombie(pid)
    }
    #[cfg(not(unix))]
    {
        true
    }
}

#[cfg(unix)]
fn is_zombie(pid: u32) -> bool {
    // /proc/PID/stat is "PID (COMMAND) STATE …"; COMMAND may itself hold ") ".
    fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        s.rfind(") ")
            .and_then(|i| s[i + 2..].chars().next())
            .is_some_and(|state| matches!(state, 'Z' | 'X'))
    })
}

/// Removes the temporary files that writers killed in the middle of a [`write_atomic`] left in
/// `dir` (not in its subfolders), for the targets `owned` accepts (by file name), and returns
/// the paths removed. A missing `dir` has none.
///
/// A temporary file is stale when the process named in it is no longer alive on this machine;
/// the files of live writers (concurrent jobs, and this process) are never touched, so a job
/// may clean up while another writes into the same folder. (The PID says nothing about a
/// writer on another machine sharing the folder: machines must split a job by output, as
/// `gascn-cli complete --shard` does, for their temporaries to be safe.)
///
/// # Errors
/// [`Error::Io`] when `dir` cannot be read or a stale file cannot be removed.
pub fn remove_stale_temps(dir: &Path, owned: impl Fn(&str) -> bool) -> Result<Vec<PathBuf>> {
    let entries = match fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(dir, e)),
    };
    let mut removed = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let name = entry.file_name();
        let Some((target, pid)) = name.to_str().and_then(temp_file_target) else {
            continue;
        };
        if !owned(target) || writer_alive(pid) {
            continue;
        }
        let path = entry.path();
        match fs::remove_file(&path) {
            Ok(()) => removed.push(path),
            // Another job cleaning the same folder got there first.
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(Error::io(&path, e)),
        }
    }
    Ok(removed)
}

/// [`remove_stale_temps`] of every target in `root` and in every folder under it (symbolic
/// links are not followed), for a job that owns the whole tree.
///
/// # Errors
/// As [`remove_stale_temps`].
pub fn remove_stale_temps_under(root: &Path) -> Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        removed.extend(remove_stale_temps(&dir, |_| true)?);
        let entries = match fs::read_dir(&dir) {
            Ok(e) => e,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
            Err(e) => return Err(Error::io(&dir, e)),
        };
        for entry in entries {
            let entry = entry.map_err(|e| Error::io(&dir, e))?;
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(entry.path());
            }
        }
    }
    Ok(removed)
}

/// Shortens a message from a parser or a file to something that fits in an error line.
pub(crate) fn clip(s: &str, max: usize) -> String {
    if s.len() <= max {
        return s.to_owned();
    }
    let mut end = max;
    while !s.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &s[..end])
}

/// Renders a line of a text file for an error message: lossy UTF-8, clipped.
pub(crate) fn show_line(line: &[u8]) -> String {
    clip(String::from_utf8_lossy(line).trim_end(), 80)
}

/// Splits `bytes` at the first `\n`: the line (without `\n` or a trailing `\r`) and the rest.
pub(crate) fn split_line(bytes: &[u8]) -> (&[u8], &[u8]) {
    let (line, rest) = match bytes.iter().position(|&b| b == b'\n') {
        Some(i) => (&bytes[..i], &bytes[i + 1..]),
        None => (bytes, &bytes[bytes.len()..]),
    };
    (line.strip_suffix(b"\r").unwrap_or(line), rest)
}

/// The number of text lines in `bytes` (a last line without `\n` counts).
pub(crate) fn count_lines(bytes: &[u8]) -> usize {
    let newlines = bytes.iter().filter(|&&b| b == b'\n').count();
    newlines + usize::from(bytes.last().is_some_and(|&b| b != b'\n'))
}

#[cfg(test)]
mod tests;
