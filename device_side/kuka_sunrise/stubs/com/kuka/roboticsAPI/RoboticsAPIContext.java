package com.kuka.roboticsAPI;

/** Stub [verify]: the application context (the type of getContext()). */
public class RoboticsAPIContext {
    /** KST: {@code getContext().getDeviceFromType(LBR.class)}. */
    public <T> T getDeviceFromType(Class<T> type) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
