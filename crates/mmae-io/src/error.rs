//! Input errors that name the file, the line and the field.
use std::fmt;

/// Bad input: which file, line and field, and what is wrong (the CLI prints it as
/// `FILE:LINE: field: message` and exits with 2).
#[derive(Debug, Clone, PartialEq)]
pub struct InputError {
    /// The file as the user named it.
    pub file: String,
    /// 1-based line number (0 when the error concerns the whole file).
    pub line: usize,
    /// Column or option name, if one is at fault.
    pub field: Option<String>,
    /// What is wrong, in words.
    pub message: String,
}

impl InputError {
    /// The error at `line` (0: the whole file) of `file`, in `field` if one is at fault (quoted from the
    /// input: at most 80 characters of it).
    pub fn new(file: &str, line: usize, field: Option<&str>, message: impl Into<String>) -> Self {
        // a field name is quoted from the input: at most 80 characters of it
        InputError { file: file.to_string(), line, field: field.map(|f| cap(f, 80)), message: message.into() }
    }
}

/// A piece of the input quoted in a message, at most `n` characters (then an ellipsis and the length).
pub fn cap(s: &str, n: usize) -> String {
    let len = s.chars().count();
    if len <= n {
        s.to_string()
    } else {
        format!("{}... ({len} characters)", s.chars().take(n).collect::<String>())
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
