# Sensor models (heli_sim/physics/sensors.py): IMU, GNSS, barometer, magnetometer, sampled
# from the true state and its derivative at sensor rates dividing timing.control_rate_hz.
# Each sensor draws from its own stream default_rng([sensors.seed, stream]).
# Generated from heli_sim/physics/parameters.py: edit the schema there, then run
#   python -m heli_control.tools.parameter_files
/**:
  ros__parameters:
    sensors:
      seed: 0                                # seed of the sensors' noise (one stream per sensor)
      imu:                                   # body rates and specific force, FRD (Kalibr/RotorS noise model)
        enabled: true                        # IMU on: body rates and specific force
        rate_hz: 200.0                       # IMU sample rate (on the control grid) (Hz)
        gyroscope_noise_density: 0.0003394   # gyroscope white noise density (std per sample = density / sqrt(period)) (rad/s/sqrt(Hz))
        gyroscope_random_walk: 3.8785e-05    # gyroscope bias random walk (bias step std = random_walk * sqrt(period)) (rad/s^2/sqrt(Hz))
        accelerometer_noise_density: 0.004   # accelerometer white noise density (m/s^2/sqrt(Hz))
        accelerometer_random_walk: 0.006     # accelerometer bias random walk (m/s^3/sqrt(Hz))
      gnss:                                  # geodetic fix and ENU velocity (pymap3d, WGS-84)
        enabled: true                        # GNSS receiver on: geodetic fix and velocity
        rate_hz: 10.0                        # GNSS fix rate (on the control grid) (Hz)
        origin: [47.3977, 8.5456, 488.0]     # geodetic origin of the NED world [latitude deg, longitude deg, altitude m] (WGS-84; the barometer takes the altitude as height above sea level)
        horizontal_noise_std: 1.0            # fix white noise std, east and north (m)
        vertical_noise_std: 2.0              # fix white noise std, up (m)
        velocity_noise_std: 0.1              # velocity white noise std, each ENU axis (m/s)
        latency_s: 0.1                       # a fix is delivered this long after it was measured, a whole number of GNSS periods (s)
      barometer:                             # ISA troposphere static pressure
        enabled: true                        # barometer on: ISA static pressure
        rate_hz: 50.0                        # barometer sample rate (on the control grid) (Hz)
        noise_std: 2.0                       # pressure white noise std (Pa)
        drift_random_walk: 0.1               # pressure drift random walk (drift step std = random_walk * sqrt(period)) (Pa/sqrt(s))
      magnetometer:                          # constant field rotated into the body, FRD
        enabled: true                        # magnetometer on: the Earth's field in the body
        rate_hz: 50.0                        # magnetometer sample rate (on the control grid) (Hz)
        field_ned: [2.16e-05, 1.4e-06, 4.25e-05] # Earth's magnetic field at the origin [north, east, down] (WMM near the default origin) (T)
        noise_std: 4.0e-07                   # field white noise std, each axis (T)
