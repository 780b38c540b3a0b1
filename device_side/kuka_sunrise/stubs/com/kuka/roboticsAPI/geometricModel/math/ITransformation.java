package com.kuka.roboticsAPI.geometricModel.math;

/** Stub: a transformation (the argument type of Tool.addChildFrame) [verify] the name. */
public interface ITransformation {
}
