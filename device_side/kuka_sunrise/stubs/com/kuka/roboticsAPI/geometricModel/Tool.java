package com.kuka.roboticsAPI.geometricModel;

import com.kuka.roboticsAPI.geometricModel.math.ITransformation;
import com.kuka.roboticsAPI.motionModel.IMotion;
import com.kuka.roboticsAPI.motionModel.IMotionContainer;

/** Stub: a tool created in code (KST attachTheToolToFlange). */
public class Tool {
    public Tool(String name, LoadData load) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public ObjectFrame addChildFrame(String name, ITransformation transformation) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public void setDefaultMotionFrame(ObjectFrame frame) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public ObjectFrame getDefaultMotionFrame() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public void attachTo(ObjectFrame parent) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    public void detach() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code _toolAttachedToLBR.moveAsync(aDirectServoMotion)}. */
    public IMotionContainer moveAsync(IMotion motion) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
