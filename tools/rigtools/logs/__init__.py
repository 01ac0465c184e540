"""The rig's recordings: `rig log` and the log files it writes (plain or
zstd-compressed), `rig replay` and process replay, `rig compress` /
`rig decompress`, `rig export --mcap` and `rig clean` of old run folders."""
