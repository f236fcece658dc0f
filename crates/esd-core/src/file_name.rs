//! Names of files made from recording data (clip ids, segment keys): the crate's one sanitiser.

/// `text` as a portable file-name part: ASCII letters, digits, `_` and `-` kept, every other
/// character (a `/` of a clip id, spaces, dots, non-ASCII) made `-`
/// (`video_050744/clip_0012` → `video_050744-clip_0012`).
pub fn slug(text: &str) -> String {
    text.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '_' || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::slug;

    #[test]
    fn clip_ids_become_one_safe_name() {
        assert_eq!(slug("video_050744/clip_0012"), "video_050744-clip_0012");
        assert_eq!(slug("../a b.é"), "---a-b--");
        assert_eq!(slug("000"), "000");
    }
}
