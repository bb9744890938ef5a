# tuned-pid: fixed gains optimised offline by `a2cpid-mav experiment tune` (scipy Nelder-Mead on
# log gains), scenario 'square' for 40 s, seed 0, no disturbance, nominal
# airframe, 40 evaluations. Cost = mean attitude RMSE [deg] + 10 x z RMSE [m]:
# 2.3291 with the static defaults, 1.9183 tuned. Laid over each scenario's
# config by `--controller tuned-pid` (axes only).
axes:
  pitch:
    static:
      kd: 0.12675172907671625
      ki: 0.04029014964769171
      kp: 0.7756636843843298
  roll:
    static:
      kd: 0.12675172907671625
      ki: 0.04029014964769171
      kp: 0.7756636843843298
  yaw:
    static:
      kd: 0.26064877326968794
      ki: 0.0
      kp: 3.2344470989565792
