package com.kuka.roboticsAPI.geometricModel;

import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;

/** Stub: a frame of the scene that can be moved (a tool's TCP, the flange). */
public class ObjectFrame {
    /** KST: {@code getDefaultMotionFrame().move(lin(...))}. */
    public IMotionContainer move(IMotion motion) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code getDefaultMotionFrame().moveAsync(aSmartServoMotion.setMode(controlMode))}. */
    public IMotionContainer moveAsync(IMotion motion) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
