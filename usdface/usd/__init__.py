"""USD helpers shared by every part of usdface: saving, validating, time samples."""
