"""What the companion and the SITL share: the bounded YAML reader with line numbers
(mtcommon.yamlio) and the locator of the shipped data, params/ and missions/ (mtcommon.data)."""
