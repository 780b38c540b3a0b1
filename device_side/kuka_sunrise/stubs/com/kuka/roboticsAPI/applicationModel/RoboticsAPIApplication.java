package com.kuka.roboticsAPI.applicationModel;

import com.kuka.roboticsAPI.RoboticsAPIContext;
import com.kuka.roboticsAPI.controllerModel.Controller;
import com.kuka.task.ITaskLogger;

/** Stub: the Sunrise application base class (KST: MatlabToolboxServer extends it). */
public abstract class RoboticsAPIApplication {
    /** KST: {@code @Override public void initialize()}. */
    public void initialize() {
    }

    /** KST: {@code @Override public void run()}. */
    public abstract void run() throws Exception;

    /** [verify] called when the application ends. */
    public void dispose() {
    }

    /** KST: {@code getController("KUKA_Sunrise_Cabinet_1")}. */
    public Controller getController(String name) {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code getContext().getDeviceFromType(LBR.class)}; [verify] the return type's name. */
    public RoboticsAPIContext getContext() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }

    /** KST: {@code getLogger().info(...)}, {@code .warn}, {@code .error}; [verify] the return type's name. */
    public ITaskLogger getLogger() {
        throw new UnsupportedOperationException("RoboticsAPI stub");
    }
}
