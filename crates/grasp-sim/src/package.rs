//! Resolving the mesh file names of a URDF without ROS.
//!
//! URDFs name meshes as `package://NAME/path/in/package`, `file:///abs/path`
//! or a path relative to the URDF's directory. ROS finds packages with
//! `rospack`; we map package names to directories ourselves
//! ([`PackageMap::insert`]). A URDF whose package is not in the map is an
//! error naming the package, never a silent search.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Package name → directory that plays the role of that ROS package's root.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct PackageMap {
    packages: BTreeMap<String, PathBuf>,
}

/// Why a mesh file name could not be resolved.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ResolveError {
    /// `package://NAME/...` with a NAME the map does not hold.
    UnknownPackage(String),
    /// `package://` with no package name, or a scheme we do not read.
    Malformed(String),
}

impl std::fmt::Display for ResolveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ResolveError::UnknownPackage(name) => write!(
                f,
                "package `{name}` is not mapped to a directory (PackageMap::insert)"
            ),
            ResolveError::Malformed(uri) => write!(
                f,
                "`{uri}` is neither package://NAME/..., file://... nor a path"
            ),
        }
    }
}

impl PackageMap {
    /// An empty map: only file paths and `file://` URIs resolve.
    pub fn new() -> PackageMap {
        PackageMap::default()
    }

    /// Maps `package://name/...` to `dir/...`.
    pub fn insert(&mut self, name: impl Into<String>, dir: impl Into<PathBuf>) -> &mut Self {
        self.packages.insert(name.into(), dir.into());
        self
    }

    /// Builder form of [`PackageMap::insert`].
    pub fn with(mut self, name: impl Into<String>, dir: impl Into<PathBuf>) -> PackageMap {
        self.insert(name, dir);
        self
    }

    /// The directory `name` maps to.
    pub fn get(&self, name: &str) -> Option<&Path> {
        self.packages.get(name).map(PathBuf::as_path)
    }

    /// The file a URDF mesh name refers to; `base_dir` is the URDF's
    /// directory, against which relative names resolve.
    pub fn resolve(&self, uri: &str, base_dir: &Path) -> Result<PathBuf, ResolveError> {
        if let Some(rest) = uri.strip_prefix("package://") {
            let (name, path) = rest.split_once('/').unwrap_or((rest, ""));
            if name.is_empty() || path.is_empty() {
                return Err(ResolveError::Malformed(uri.to_string()));
            }
            let dir = self
                .get(name)
                .ok_or_else(|| ResolveError::UnknownPackage(name.to_string()))?;
            return Ok(dir.join(path));
        }
        if let Some(path) = uri.strip_prefix("file://") {
            return Ok(PathBuf::from(path));
        }
        if uri.contains("://") || uri.is_empty() {
            return Err(ResolveError::Malformed(uri.to_string()));
        }
        Ok(base_dir.join(uri))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn resolves_packages_files_and_relative_paths() {
        let map = PackageMap::new().with("robotiq", "/data/robotiq_2f85/robotiq");
        let base = Path::new("/urdf");
        assert_eq!(
            map.resolve("package://robotiq/meshes/a.stl", base).unwrap(),
            PathBuf::from("/data/robotiq_2f85/robotiq/meshes/a.stl")
        );
        assert_eq!(
            map.resolve("file:///abs/b.stl", base).unwrap(),
            PathBuf::from("/abs/b.stl")
        );
        assert_eq!(
            map.resolve("meshes/c.obj", base).unwrap(),
            PathBuf::from("/urdf/meshes/c.obj")
        );
        assert_eq!(
            map.resolve("package://other/x.stl", base),
            Err(ResolveError::UnknownPackage("other".into()))
        );
        assert!(matches!(
            map.resolve("package://robotiq", base),
            Err(ResolveError::Malformed(_))
        ));
        assert!(matches!(
            map.resolve("http://x/y.stl", base),
            Err(ResolveError::Malformed(_))
        ));
    }
}
