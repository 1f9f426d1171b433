//! YAML text read with its nesting bounded first. The YAML parser scans deeply nested flow
//! collections (`[[[[…` or `{{{{…`) in time quadratic in the depth: a one-megabyte file of
//! brackets takes minutes. Every YAML trocar reads (robot.yaml, procedures, tools, options, node
//! parameters) goes through [`from_str`].

/// Deepest nesting of flow collections (`[`, `{`) accepted.
pub const MAX_YAML_DEPTH: usize = 64;

/// Why a YAML text was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum YamlError {
    #[error("collections nested deeper than {max} (line {line})")]
    TooDeep { max: usize, line: usize },
    #[error("{0}")]
    Syntax(String),
}

/// The deepest flow-collection nesting of `text` (brackets inside quotes and comments do not
/// count), or the line where it passes [`MAX_YAML_DEPTH`].
pub fn check_nesting(text: &str) -> Result<(), YamlError> {
    let (mut depth, mut line) = (0usize, 1usize);
    let mut quote: Option<char> = None;
    let (mut comment, mut escaped) = (false, false);
    let mut prev = ' ';
    for c in text.chars() {
        match (quote, c) {
            (_, '\n') => {
                line += 1;
                comment = false;
            }
            _ if comment => {}
            _ if escaped => escaped = false,
            (Some('"'), '\\') => escaped = true,
            (Some(q), c) if c == q => quote = None,
            (Some(_), _) => {}
            // A quote opens a quoted scalar only where a scalar starts (not in "arm's").
            (None, '\'' | '"')
                if matches!(prev, ' ' | '\t' | '\n' | '[' | '{' | ',' | ':' | '-') =>
            {
                quote = Some(c);
            }
            (None, '#') if prev.is_whitespace() => comment = true,
            (None, '[' | '{') => {
                depth += 1;
                if depth > MAX_YAML_DEPTH {
                    return Err(YamlError::TooDeep {
                        max: MAX_YAML_DEPTH,
                        line,
                    });
                }
            }
            (None, ']' | '}') => depth = depth.saturating_sub(1),
            _ => {}
        }
        prev = c;
    }
    Ok(())
}

/// [`check_nesting`], then `serde_yaml::from_str`.
pub fn from_str<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, YamlError> {
    check_nesting(text)?;
    serde_yaml::from_str(text).map_err(|e| YamlError::Syntax(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deep_flow_nesting_is_refused_and_quoted_brackets_do_not_count() {
        let deep = "a: ".to_string() + &"[".repeat(MAX_YAML_DEPTH + 1);
        assert_eq!(
            check_nesting(&deep),
            Err(YamlError::TooDeep {
                max: MAX_YAML_DEPTH,
                line: 1
            })
        );
        let ok = format!(
            "a: [{}]\nb: '{}' # {}\n",
            "[]".repeat(3),
            "[".repeat(100),
            "{".repeat(100)
        );
        assert_eq!(check_nesting(&ok), Ok(()));
        let nested = "[".repeat(MAX_YAML_DEPTH) + &"]".repeat(MAX_YAML_DEPTH);
        assert_eq!(check_nesting(&nested), Ok(()));
        // Found by fuzzing: an apostrophe inside a plain scalar does not open a quote.
        let apostrophe = "a: the arm's tip\nb: ".to_string() + &"{".repeat(100);
        assert!(matches!(
            check_nesting(&apostrophe),
            Err(YamlError::TooDeep { line: 2, .. })
        ));
        let escaped = "a: \"\\\" [\"\nb: ".to_string() + &"[".repeat(100);
        assert!(matches!(
            check_nesting(&escaped),
            Err(YamlError::TooDeep { line: 2, .. })
        ));
    }
}
