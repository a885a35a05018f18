"""What the companion and the SITL share: the bounded YAML reader with line numbers
(mtcommon.yamlio), the locator of the shipped data, params/ and missions/ (mtcommon.data),
and the command lines' help format and --version (mtcommon.argparsing)."""
