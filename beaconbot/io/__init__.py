"""What a person reads (outputs): summary.json and the CSVs written atomically
(`outputs`, `estimate_csv`), the rerun recording (`recording`), the offscreen MP4
(`video`) and figures (`figures`), all from an `episode.record.EpisodeRecord`. May import
`episode` (the record), `sim` (rendering), `sensors`, and the bottom layer.
"""
