%YAML:1.: 3
   cols: 3
   dt: d
300-e, 0.03 ]
aAvg_reprojocn_iteerr, M-,1.0e-03, or: 0.42
