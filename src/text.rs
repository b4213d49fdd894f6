//! Text helpers the file readers share.

/// A token for a message, shortened to 40 characters.
pub(crate) fn shorten(text: &str) -> String {
    const MAX: usize = 40;
    if text.chars().count() <= MAX {
        text.to_string()
    } else {
        let mut s: String = text.chars().take(MAX).collect();
        s.push('…');
        s
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn long_tokens_are_cut_at_40_characters() {
        assert_eq!(super::shorten("abc"), "abc");
        let long = "é".repeat(50);
        assert_eq!(super::shorten(&long), format!("{}…", "é".repeat(40)));
    }
}
