package com.kuka.roboticsAPI.motionModel;

import java.util.concurrent.TimeUnit;

import com.kuka.roboticsAPI.motionModel.controlModeModel.IMotionControlMode;

/** Stub [verify]: hold the position under a control mode for a time (-1: until cancelled). */
public class PositionHold implements IMotion {
    public PositionHold(IMotionControlMode mode, long time, TimeUnit unit) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
