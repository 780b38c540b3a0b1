"""The pure sEMG core: streaming filters, calibration (NMF), online estimation."""
