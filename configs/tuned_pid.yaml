# tuned-pid: fixed gains optimised offline by `a2cpid-mav experiment tune` (scipy Nelder-Mead on
# log gains), scenario 'square' for 40 s, seed 0, its airframe, no
# disturbance, 40 evaluations. Cost = mean attitude RMSE [deg] + 10 x z RMSE [m]:
# 2.2037 at the start (the static defaults, roll/pitch K_i 0.05 for the log search),
# 1.6241 tuned. Laid over each scenario's config by `--controller tuned-pid` (axes only).
# (The defaults themselves, K_i 0, cost 2.129. 40 evaluations counted the start twice: 39 were flown.)
axes:
  pitch:
    static:
      kd: 0.15979566009672563
      ki: 0.04168446524386444
      kp: 0.9708459119624484
  roll:
    static:
      kd: 0.15979566009672563
      ki: 0.04168446524386444
      kp: 0.9708459119624484
  yaw:
    static:
      kd: 0.20097265298623443
      ki: 0.0
      kp: 3.6476195105489224
