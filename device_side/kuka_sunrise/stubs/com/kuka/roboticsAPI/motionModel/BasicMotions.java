package com.kuka.roboticsAPI.motionModel;

/** Stub: KST: {@code import static ...BasicMotions.ptp; ptp(q1, …, q7)}. */
public final class BasicMotions {
    private BasicMotions() {
    }

    public static PTP ptp(double... joints) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
