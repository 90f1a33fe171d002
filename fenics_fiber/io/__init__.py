"""Files: atomic, checksummed writes and verified reads (files), the results document
(results), XDMF time series (xdmf) and the one reader of a study directory (study_files)."""
