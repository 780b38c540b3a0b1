package com.kuka.roboticsAPI.motionModel;

/** Stub: KST: {@code ptp(q1, …, q7).setJointVelocityRel(v)}. */
public class PTP implements IMotion {
    public PTP setJointVelocityRel(double v) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
