//! Input errors that name the file, the line and the field.
use std::fmt;

#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    pub file: String,
    /// 1-based line number (0 when the error concerns the whole file).
    pub line: usize,
    /// Column or option name, if one is at fault.
    pub field: Option<String>,
    pub message: String,
}

impl InputError {
    pub fn new(file: &str, line: usize, field: Option<&str>, message: impl Into<String>) -> Self {
        InputError { file: file.to_string(), line, field: field.map(str::to_string), message: message.into() }
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.file)?;
        if self.line > 0 {
            write!(f, ":{}", self.line)?;
        }
        if let Some(fl) = &self.field {
            write!(f, ": field '{fl}'")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for InputError {}
