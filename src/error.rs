//! Library errors. Bad input is an error value naming the field and the reason, never a panic.

use thiserror::Error;

/// Everything that can go wrong in the library.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum Error {
    /// A scene field has a value outside its allowed range or of the wrong kind.
    #[error("scene field `{field}`: {reason}")]
    InvalidScene { field: String, reason: String },
    /// The scene text is not valid TOML or does not match the scene schema.
    #[error("scene: {0}")]
    Parse(String),
    /// The run would need more particles or memory than allowed.
    #[error("scene too large: {0}")]
    TooLarge(String),
    /// The numerical solution failed (time-step collapse, inverted particle, NaN).
    #[error("numerical failure at t = {time:.6e} s, particle {particle}: {reason}")]
    Numerical {
        time: f64,
        particle: usize,
        reason: String,
    },
    /// A call was made with an invalid argument.
    #[error("invalid argument `{name}`: {reason}")]
    InvalidArgument { name: String, reason: String },
    /// I/O failed.
    #[error("i/o: {0}")]
    Io(String),
}

impl Error {
    /// Shorthand for [`Error::InvalidScene`].
    pub fn scene(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidScene {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

impl From<std::io::Error> for Error {
    fn from(e: std::io::Error) -> Self {
        Error::Io(e.to_string())
    }
}

/// A number for a message: as written (`500`, `2e-5`, `0.3`) while that is short, else in
/// exponent form (`1e-300`, `1.7976931348623157e308`) instead of hundreds of digits.
pub fn num(v: f64) -> String {
    let plain = format!("{v}");
    if plain.len() <= 12 {
        plain
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    /// Short numbers as written, long ones in exponent form.
    #[test]
    fn numbers_in_messages_stay_short() {
        assert_eq!(super::num(500.0), "500");
        assert_eq!(super::num(2e-5), "0.00002");
        assert_eq!(super::num(0.3), "0.3");
        assert_eq!(super::num(1e-300), "1e-300");
        assert_eq!(super::num(1e30), "1e30");
        assert_eq!(super::num(f64::MAX), "1.7976931348623157e308");
        assert_eq!(super::num(f64::NAN), "NaN");
    }
}
