//! One error type for the whole core. Every variant names the field (or input) that is wrong, so the
//! Python layer can show it as it is.

/// An input the renderer cannot work with. The message always names the offending field and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A volume (grid or voxel data) is malformed: zero-sized axis, wrong length, NaN voxels, ...
    #[error("volume: {0}")]
    Volume(String),
    /// A transfer function or label table is malformed: points out of order, NaN, negative opacity, ...
    #[error("{field}: {message}")]
    TransferFunction { field: String, message: String },
    /// A camera cannot produce rays: position at the focal point, view up along the view direction, ...
    #[error("camera: {0}")]
    Camera(String),
    /// Render settings or property values out of their domain (image size, sample distance, ...).
    #[error("{field}: {message}")]
    Setting { field: String, message: String },
    /// The render's [`crate::render::Cancel`] flag was set before the frame finished.
    #[error("cancelled: the render was stopped before the image was finished")]
    Cancelled,
}

impl Error {
    pub fn setting(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::Setting { field: field.into(), message: message.into() }
    }

    pub fn tf(field: impl Into<String>, message: impl Into<String>) -> Self {
        Error::TransferFunction { field: field.into(), message: message.into() }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
